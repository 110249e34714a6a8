# A cautious EKF, the default until the thirteenth session (docs/localisation.md: python -m
# slam.run --config configs/cautious.yaml): twice the drive's odometry noise, every line fused
# however old its returns, lost fixes only ever confirmed (never taken meanwhile) and searched
# around the estimate alone, within 35 deg, the robot's own cells free in the navigation
# function, no place fix forced after an escape. Measured against today's default (EKF-driven,
# seeds 0-19 / 20-39): the tour's mean NEES 1.91 / 3.45, below the band [2.02, 4.16] on the
# first half (default 2.38 / 3.04), final heading 2.8 / 3.2 deg median (1.9 / 1.6); the
# kidnapping on seeds 0-59 515 of 540 goals with 68 contacts, back within 10 cm / 3 deg in 55
# of 60 runs (default 535/540, 35 contacts, 59/60); the slip bursts 101 of 180 goals (152).
localisation:
  odometry:
    k_r_m: 5.0e-5         # twice the drive's slip, 0.5 cm/sqrt(m) per wheel, squared
    k_l_m: 5.0e-5
  update_min_new_points: 0
  lost_fix_adopt: false
  echo_updates: false     # the default until the sixteenth session
navigation:
  dwa:
    navfn_free_robot: true
    progress_in: cost     # the default until the fifteenth session
    coastal_weight: 2.0   # ... until the sixteenth
    still_reference_weight: 1.0
  stuck_place_fix: false
  lost_fix_rings: 0
  lost_fix_search_deg: 35.0
