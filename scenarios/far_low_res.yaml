# From 40 m behind and 20 m up the car's visible box is about 9 x 12 px at 320x240
# (median over the first 4 s with the oracle follower, seed 0).
description: Far car seen from 40 m behind and 20 m up (a target of about 9 x 12 px at 320x240)
seed: 0
duration_s: 20
world:
  preset: urban_night
drone:
  distance_m: 40
  height_m: 20
success:
  min_lock_fraction: 0.4
# Regression: ADTrack's box does not shrink with the receding car, so its IoU falls
# below 0.3 (while on the car) and the servo falls back; BACF holds lock.
regression:  # baseline: python -m scenarios.regression --baseline far_low_res
  resolution: [320, 240]
  duration_s: 6
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: fails
      max_lock_fraction: 0.63  # measured 0.573 (seed 0); margin 0.05
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
