# Stars only (0.0015 lux): the drone's own spotlight lights the road ahead.
# The beam is wide (25/45 deg half-angles) so that the edge of its pool stays
# near the image border: a narrow beam (12/25 deg) draws a sharp bright circle
# that moves with the camera, and both adtrack and bacf locked onto it within
# 0.6 s (lock fraction 0.02, seed 0).
description: Moonless rural road lit only by the drone's wide spotlight and the car's own lights
seed: 0
duration_s: 20
world:
  preset: moonless_rural
lighting:
  spotlight:
    intensity_cd: 40000
    pitch_deg: -35
    inner_angle_deg: 25
    outer_angle_deg: 45
drone:
  distance_m: 15
  height_m: 10
success:
  min_lock_fraction: 0.4
# Regression: through the calibrated moonless camera (issue 13) ADTrack never loses the
# car (IoU >= 0.1 throughout) but its box overlaps it by less than 0.3 on most frames
# (lock 0.135); BACF loses it for 6.5 s of the 8, so it is expected to fail.
regression:  # baseline: python -m scenarios.regression --baseline moonless_spotlight
  resolution: [160, 120]
  duration_s: 8
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.08  # measured 0.135 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: fails
      min_longest_loss_s: 6.0  # measured 6.520 s (seed 0); margin 0.5 s
