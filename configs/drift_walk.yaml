# Walls refitted with the odometry drift their returns share (docs/localisation.md,
# "Segmenters on replayed sonar data"): a Kalman pass over each Hough wall's returns, oldest
# first, the wall drifting between them as the relative pose does (slam.hough.drift_refit),
# instead of the weighted fit plus the returns' mean drift.
# python -m slam.run --config configs/drift_walk.yaml. Against the default (twenty-sixth
# session): the Hough walls' sigma_alpha 1.06 deg and sigma_r 0.95 cm, 0.98 deg and 0.66 cm on
# the lines the EKF takes (python -m slam.linetrials --config configs/drift_walk.yaml --runs
# 20), against 1.16 deg, 0.97 cm, 1.04 deg and 0.69 cm; EKF-driven tours 0-39: EKF 0.048 m
# median (0.045), final heading 1.35 deg (1.09), NEES 3.04 (2.87), no contact; the 100-seed
# sweep 0.0485 m (0.052), 56 runs within 5 cm (44), 871 goals truly reached (859). Not the
# default: the tours are not better, the slip bursts of configs/faults/ touched 7 times against
# once (all seven fault rows, seeds 0-39: 10 contacts against 6, 2,295 goals truly reached
# against 2,308), and the pose graph's re-association broke 3 of the 100 sweep runs' graphs
# (0.19-0.34 m, the default's worst 0.075 m) and 1 of the 40 tours' (0.29 m).
localisation:
  line_drift: walk
