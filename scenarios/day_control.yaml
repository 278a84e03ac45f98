description: Daytime control run (sunlit city, lights off) with the all-day tracker preset
seed: 0
duration_s: 20
world:
  preset: day
drone:
  distance_m: 15
  height_m: 10
tracker:
  preset: adtrack_allday
success:
  min_lock_fraction: 0.7
regression:  # baseline: python -m scenarios.regression --baseline day_control
  resolution: [160, 120]
  duration_s: 6
  seeds: [0]
  expect:
    - tracker: adtrack_allday
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
