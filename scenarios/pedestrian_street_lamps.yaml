description: Pedestrian walking on the pavement between pools of street-lamp light
seed: 0
duration_s: 25
# No trees: street-tree crowns over the pavement hide a walker for seconds from
# any chasing height; here the difficulty is the light (lamp pools and dark gaps).
world:
  preset: urban_night
  layout:
    trees: 0
targets:
  - kind: pedestrian
    colour: [0.45, 0.40, 0.10]
    motion:
      type: road
      lane: pavement
      cruise_speed_mps: 1.4
drone:
  distance_m: 8
  height_m: 6
success:
  min_lock_fraction: 0.5
regression:  # baseline: python -m scenarios.regression --baseline pedestrian_street_lamps
  resolution: [160, 120]
  duration_s: 8
  seeds: [0, 1]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0), 1.000 (seed 1); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0), 0.000 s (seed 1); margin 0.5 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.95  # measured 1.000 (seed 0), 1.000 (seed 1); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0), 0.000 s (seed 1); margin 0.5 s
