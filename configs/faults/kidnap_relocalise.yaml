# The kidnapping of kidnap.yaml with the optional re-localisation of docs/reliability.md
# (python -m slam.run --config configs/faults/kidnap_relocalise.yaml --seed S): the divergence
# test looks at the lines of the newest returns only, and a lost filter whose lines are all
# turned alike off the axes re-localises its heading and position against the grid.
sonar_filter: confirmed
navigation:
  confirm_steps: 10
  memory_min_hits: 2
  memory_horizon_s: 10.0
localisation:
  divergence_fresh_readings: 80
  relocalise_heading: true
sim:
  faults:
    kidnaps:              # carried 0.5 m and turned 20 deg at 120 s, the wheels still
      - {t_s: 120.0, distance_m: 0.5, turn_deg: 20.0}
