# The default scenario: what `adtrack run` runs without arguments.
description: Urban night car chase under sodium street lamps, with distractor cars and pedestrians
seed: 0
duration_s: 20
world:
  preset: urban_night
drone:
  distance_m: 15
  height_m: 10
tracker:
  preset: adtrack
success:
  min_lock_fraction: 0.6
regression:  # baseline: python -m scenarios.regression --baseline urban_night_car
  resolution: [320, 240]
  duration_s: 6
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
