# A shorter scan buffer once F0 is known (docs/localisation.md, its first bullet): 1.5 m and a
# quarter turn of returns instead of 3 m and 2 pi + 0.5, which the search for F0 keeps.
# python -m slam.run --config configs/short_buffer.yaml. Against the default (twenty-second
# session): the Hough walls' sigma_alpha on the odometry-registered buffer 1.01 deg, sigma_r
# 0.67 cm (python -m slam.linetrials --config configs/short_buffer.yaml --runs 20; 0.88 deg
# on the lines the EKF takes), against 1.26 deg and 1.03 cm; EKF-driven tours 0-39: EKF
# 0.057 m median (0.057), final heading 31 of 40 within 2 deg (30), NEES 2.76 / 3.35; the
# 100-seed sweep 0.059 m (0.058), heading 1.17 deg (1.44), NEES 3.03 (3.31), worst run
# 0.323 m (0.174). Not the default: the kidnapping with re-localisation had 4 contacts
# against 2 and 358/360 goals, the slip bursts 10 contacts against 4 (seeds 0-39), though on
# few seeds (seven seed-rows against eight; the divergence test fires as early with either
# buffer: which place fixes agree after a kidnapping differs with the path).
localisation:
  scan:
    track_length_m: 1.5
    track_turn_rad: 1.5707963267948966   # pi / 2
