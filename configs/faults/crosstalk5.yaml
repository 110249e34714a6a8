# Fault scenario of docs/reliability.md (python -m slam.run --config configs/faults/crosstalk5.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2
  memory_horizon_s: 10.0
sim:
  faults:
    crosstalk_prob: 0.05  # 5 % of the readings are a neighbour's
