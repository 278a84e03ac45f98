# Glare and flicker: a strong veiling-glare halo around every visible source,
# brighter lamps, two oncoming cars with headlights, and a third of the street
# lamps failing (seeded random lit/dark switching, 1.5 s lit / 0.4 s dark on
# average) with a 40 % 100 Hz mains ripple while lit (sim.world.LampConfig.flicker).
description: Headlight and lamp glare (wide halo, bright lamps, oncoming cars) with a third of the lamps failing and mains ripple
seed: 0
duration_s: 20
world:
  preset: urban_night
lighting:
  glare_fraction: 0.25
  glare_sigma_px: 5.0
  lamps:
    intensity_cd: 6000
    flicker: failing
    flicker_fraction: 0.33
    mains_hz: 50
    modulation_depth: 0.4
    mean_on_s: 1.5
    mean_off_s: 0.4
    dim_level: 0.0
targets:
  - kind: car
    colour: [0.5, 0.05, 0.04]
  - kind: car
    name: oncoming car 1
    colour: [0.8, 0.8, 0.8]
    lights_on: true
    motion:
      type: road
      cruise_speed_mps: 11
  - kind: car
    name: oncoming car 2
    colour: [0.1, 0.1, 0.1]
    lights_on: true
    motion:
      type: road
      cruise_speed_mps: 9
drone:
  distance_m: 15
  height_m: 10
success:
  min_lock_fraction: 0.4
regression:  # baseline: python -m scenarios.regression --baseline lamp_flicker_glare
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
