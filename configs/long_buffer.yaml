# The default before the twenty-seventh session (docs/localisation.md, "The default since the
# twenty-seventh session"): the scan buffer keeps the search's 3 m and 2 pi + 0.5 of turning
# once F0 is known, and each wall is the weighted Hough fit with its returns' mean odometry
# drift added to its covariance. python -m slam.run --config configs/long_buffer.yaml.
# Against today's default: the Hough walls' sigma_alpha on the odometry-registered buffer
# 1.16 deg and sigma_r 0.97 cm on its own route (python -m slam.linetrials --runs 20
# --config configs/long_buffer.yaml), against 0.94 deg and 0.69 cm; EKF-driven tours 0-39:
# EKF 0.045 / 0.047 m median (0.049 / 0.047), 352 goals truly reached (348), no contact;
# the 100-seed sweep 0.052 m (0.049), worst 0.162 m (0.116); the seven fault rows of
# configs/faults/, seeds 0-39: 6 contacts (1), 2,459 goals (2,470).
localisation:
  line_drift: mean
  scan:
    track_length_m: null
    track_turn_rad: null
