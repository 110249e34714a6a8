# EKF SLAM for the walls the map gains (docs/localisation.md, first bullet): each new wall
# along an F0 axis has its distance in the filter's state, correlated with the pose.
# python -m slam.run --config configs/wall_states.yaml. Against the default (EKF-driven tours,
# seeds 0-19 / 20-39): final heading 1.0 / 1.6 deg median (2.2 / 1.8), EKF 0.049 / 0.058 m
# (0.048 / 0.060), NEES 2.91 / 2.97; the 100-seed sweep 1.48 deg (1.61), 0.058 m (0.059);
# the faults of seeds 0-19 as with the default. But the 20-tour mission (make bench) fails
# with it: seed 0 lost at 1,610 s for good, 122/180 goals, 5 collisions; seed 1 152/180, 3;
# seed 2 51/180, 0 (the default: 180/180, 0; 180/180, 0; 179/180, 2), so it is not the
# default. Those figures are the seventeenth session's. With the eighteenth session's
# default (the echo memory's arc trimming and the door rule) it gains nothing on the tours:
# EKF 0.053 / 0.063 m (0.052 / 0.057), final heading 1.4 / 2.2 deg (1.3 / 2.2), NEES
# 3.16 / 3.30 (3.15 / 3.29); 20 tours 112, 178 and 168 of 180 goals on seeds 0-2, with
# the door rule but without the trimming.
localisation:
  wall_states: true
