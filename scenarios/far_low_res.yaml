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
# Regression: through the calibrated urban night camera (issue 13) both ADTrack and BACF
# keep the 5-10 px car locked for the 6 s (BACF lost the overlap on almost half the
# frames before the calibration).
regression:  # baseline: python -m scenarios.regression --baseline far_low_res
  resolution: [320, 240]
  duration_s: 6
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: bacf  # holds since the calibrated camera (issue 13); failed before (0.560)
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: adtrack_plus  # ours (docs/adtrack_plus.md)
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
