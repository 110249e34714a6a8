# Fault scenario of docs/reliability.md (python -m slam.run --config configs/faults/slip_bursts.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2
  memory_horizon_s: 10.0
sim:
  faults:
    slip_bursts:          # the wheels roll +-10 % more than the encoders say, for 2 s
      - {t_s: 60.0, duration_s: 2.0, left: 0.1, right: -0.1}
      - {t_s: 130.0, duration_s: 2.0, left: -0.1, right: 0.1}
