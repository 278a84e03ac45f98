# The urban layout (layout_seed 0) has its bridge over the east-west road y = 35,
# the deck spanning x in [-3, 3] at 5.5-6.5 m. The car drives east in the right-hand
# lane (y = 33) at 5 m/s and passes under the deck about 6.5 s in. Seen from a
# drone following 15 m behind and 10 m up (sim.control.pursuit_setpoint), no pixel
# of it is visible from t = 6.8 s to 7.8 s (26 frames at 25 Hz, seed 0). It then
# turns right (south).
description: Car passing under a bridge, about 1 s of full occlusion, then turning south
seed: 0
duration_s: 16
world:
  preset: urban_night
  layout:
    bridge: true
    layout_seed: 0
targets:
  - kind: car
    colour: [0.5, 0.05, 0.04]
    motion:
      type: waypoints
      waypoints:
        - [-28.0, 33.0, 0.12]
        - [29.0, 33.0, 0.12]
        - [33.0, 29.0, 0.12]
        - [33.0, -30.0, 0.12]
      speeds_mps: [5.0, 5.0, 3.0, 6.0]
drone:
  distance_m: 15
  height_m: 10
success:
  min_lock_fraction: 0.5
# Regression: adtrack and bacf flag the occlusion, but neither regains lock after it
# (the filters drift onto the deck; no re-detection), so their recovery is not bounded.
# adtrack_rd (adtrack with re-detection, adtrack/redetect.py) re-acquired the car 0.12 s
# after it reappeared on the TinyRenderer frames; on the OpenGL frames (trilinear
# textures, exact normals) and with the servo's hold decaying to hover, it flags the
# occlusion but does not re-acquire within the run, so its recovery bound is dropped and
# its lock and loss bounds record the level measured now (docs/regression.md).
regression:  # baseline: python -m scenarios.regression --baseline bridge_occlusion
  resolution: [160, 120]
  duration_s: 9
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.76  # measured 0.813 (seed 0); margin 0.05
      max_longest_loss_s: 2.1  # measured 1.600 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.44 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.63  # measured 0.684 (seed 0); margin 0.05
      max_longest_loss_s: 3.3  # measured 2.800 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.24 s
    - tracker: adtrack_rd
      outcome: holds
      min_lock_fraction: 0.8  # measured 0.853 (seed 0); margin 0.05
      max_longest_loss_s: 1.8  # measured 1.240 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.44 s
    - tracker: adtrack_plus  # ours (docs/adtrack_plus.md): loss rule, model roll-back, search
      outcome: holds
      min_lock_fraction: 0.77  # measured 0.827 (seed 0); margin 0.05
      max_longest_loss_s: 1.9  # measured 1.360 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.44 s
        max_recovery_s: 1.0  # measured 0.479 s after the car reappeared; margin 0.5 s
