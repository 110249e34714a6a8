# Run settings for sonars with false and lost echoes (python -m slam.run --config
# configs/faulty_sonar.yaml): the confirmed-echo filter (slam/sonarfilter.py) before the
# localiser, navigator and grid, and behaviour triggers (wall ahead, corners) that must hold
# for 10 periods (0.5 s). See README, "Reliability".
sonar_filter: confirmed
navigation:
  confirm_steps: 10
