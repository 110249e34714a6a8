# Fault scenario of docs/reliability.md (python -m slam.run --config configs/faults/encoder_glitch.yaml --seed S),
# with the settings of configs/faulty_sonar.yaml.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2
  memory_horizon_s: 10.0
sim:
  faults:
    encoder_glitches:     # the left count jumps by 1 rad at 90 s
      - {t_s: 90.0, wheel: left, jump_rad: 1.0}
