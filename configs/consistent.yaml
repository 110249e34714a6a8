# A consistent EKF (README "Localisation": python -m slam.run --config configs/consistent.yaml):
# the odometry noise of the default drive itself and no line fused twice, for studies of the
# filter's consistency (NEES, NIS). Measured on the EKF-driven tour: mean NEES 2.37 / 3.08 on
# seeds 0-19 / 20-39, inside the band [2.02, 4.16] on both (the default: 1.91 / 3.45), 360/360
# goals, the same accuracy; 2.76 on the 100-seed sweep, inside [2.54, 3.50] (2.15), measured
# before the door retreat and stuck_place_fix. The default keeps a margin because the
# kidnapped runs need it: 517 of 540 goals on 60 seeds against 524.
localisation:
  odometry:
    k_r_m: 2.5e-5         # the drive's slip, 0.5 cm/sqrt(m) per wheel, squared (default 5e-5)
    k_l_m: 2.5e-5
  update_min_new_points: 1  # a line must hold a return taken since the last extraction
navigation:
  dwa:
    # Inside an echo smear the navigation function leads out instead of making the robot's
    # cells a pit: without it, this filter's sweep had 9 collisions (the runs looked at: a
    # stuck escape just after the right door).
    navfn_free_robot: false
  # After an escape, a place fix whatever the std: a consistent filter's std is smaller, and
  # an estimate 10 cm off with a std of 7.5 cm kept seed 11 from ghost_default.
  stuck_place_fix: true
