# Fault scenario of docs/reliability.md (python -m slam.run --config configs/faults/kidnap.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2
  memory_horizon_s: 10.0
sim:
  faults:
    kidnaps:              # carried 0.5 m and turned 20 deg at 120 s, the wheels still
      - {t_s: 120.0, distance_m: 0.5, turn_deg: 20.0}
