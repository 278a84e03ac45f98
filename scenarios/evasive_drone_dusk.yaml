description: Small drone at dusk flying evasive jinks away from the chaser
seed: 0
duration_s: 20
world:
  preset: dusk
  distractors: false
targets:
  - kind: drone
    colour: [0.7, 0.7, 0.72]
    motion:
      type: evasive_flight
      start: [0.0, 35.0, 18.0]
      cruise_speed_mps: 4.0
      evade_speed_mps: 8.0
      evade_radius_m: 20.0
      altitude_m: [12.0, 30.0]
drone:
  distance_m: 10
  height_m: 2
success:
  min_lock_fraction: 0.4
# Regression: through the calibrated dusk camera ADTrack locks a fifth of the frames
# (IoU >= 0.3) and loses the small drone for at most about 2 s; BACF loses it for over
# 7 s, so it is expected to fail on its longest loss.
regression:  # baseline: python -m scenarios.regression --baseline evasive_drone_dusk
  resolution: [320, 240]
  duration_s: 12
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.14  # measured 0.193 (seed 0); margin 0.05
      max_longest_loss_s: 2.6  # measured 2.080 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: fails
      min_longest_loss_s: 6.9  # measured 7.480 s (seed 0); margin 0.5 s
