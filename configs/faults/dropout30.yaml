# Fault scenario of README "Reliability" (python -m slam.run --config configs/faults/dropout30.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
sim:
  sonar:
    dropout_prob: 0.3     # 30 % of the echoes lost
