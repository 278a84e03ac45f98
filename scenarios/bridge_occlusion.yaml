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
# adtrack_rd (adtrack with re-detection, adtrack/redetect.py) stops learning when the
# PSR drops, holds the last reliable box while the car is hidden and re-acquires it;
# under IBVS the coasting drone has closed in meanwhile (the car's box doubles), so the
# re-acquired box, at the old scale on the front of the car, falls below IoU 0.1 again
# at 7.80 s (the 1.24 s loss to the end of the run; docs/regression.md).
regression:  # baseline: python -m scenarios.regression --baseline bridge_occlusion
  resolution: [160, 120]
  duration_s: 9
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.63  # measured 0.680 (seed 0); margin 0.05
      max_longest_loss_s: 3.3  # measured 2.800 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.32 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.64  # measured 0.693 (seed 0); margin 0.05
      max_longest_loss_s: 3.3  # measured 2.720 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.36 s
    - tracker: adtrack_rd
      outcome: holds
      min_lock_fraction: 0.63  # measured 0.684 (seed 0); margin 0.05
      max_longest_loss_s: 1.8  # measured 1.240 s (seed 0); margin 0.5 s
      occlusion:
        min_hidden_s: 0.5
        flagged: true  # measured flagged at 6.32 s
        max_recovery_s: 0.7  # measured 0.12 s; margin 0.5 s
