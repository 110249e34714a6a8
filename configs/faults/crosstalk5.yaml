# Fault scenario of README "Reliability" (python -m slam.run --config configs/faults/crosstalk5.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
sim:
  faults:
    crosstalk_prob: 0.05  # 5 % of the readings are a neighbour's
