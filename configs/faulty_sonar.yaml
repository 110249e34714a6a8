# Run settings for sonars with false and lost echoes (python -m slam.run --config
# configs/faulty_sonar.yaml): the confirmed-echo filter (slam/sonarfilter.py) before the
# localiser, navigator and grid, and behaviour triggers (wall ahead, corners) that must hold
# for 10 periods (0.5 s), and an echo memory that needs two readings per obstacle and
# forgets after 10 s. See docs/reliability.md.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2       # an obstacle needs echoes from two readings 0.5 s apart at most
  memory_horizon_s: 10.0   # and false ones are forgotten sooner (default 30 s)
