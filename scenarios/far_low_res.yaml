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
# Regression: on the OpenGL frames ADTrack keeps the 5-10 px car locked for the 6 s;
# BACF's box loses the overlap (IoU < 0.3) for almost half the frames while the servo
# falls back, so it is expected to stay below ADTrack's level.
regression:  # baseline: python -m scenarios.regression --baseline far_low_res
  resolution: [320, 240]
  duration_s: 6
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: fails
      max_lock_fraction: 0.61  # measured 0.560 (seed 0); margin 0.05
    - tracker: adtrack_plus  # ours (docs/adtrack_plus.md)
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
