# UAVDark135 / DarkTrack2021 style from higher up: 90 m above the street (98 m slant
# range, 66 deg down) with a long zoom (30 deg horizontal field of view), a grey car
# (like most of the traffic) among eight other cars and the preset's distractors. Pinhole
# size at the start: 1.8 m * 597 px / 98.5 m = 11 px across, (4.5 sin 66 + 1.48 cos 66) m
# * 597 px / 98.5 m = 29 px along (fx = 160 / tan(15 deg) = 597 px).
description: Grey target car among traffic seen from 90 m up and 40 m behind with a 30 deg zoom (a box of about 11 x 29 px at 320x240)
seed: 0
duration_s: 20
world:
  preset: urban_night
camera:
  hfov_deg: 30
drone:
  distance_m: 40
  height_m: 90
# Traffic: three cars on the target's road at its speed (those in its lane keep their
# gaps), one on each crossing road at the ends of it, three anywhere; about
# 1.6 other targets in view per frame over the first 6 s with ADTrack + IBVS.
targets:
  - kind: car
    name: target car
    colour: [0.3, 0.3, 0.31]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 16  # the north-south road x = 35 m, 30 % along it
      start_fraction: 0.3
  - kind: car
    name: traffic car 1 (white)
    colour: [0.7, 0.7, 0.68]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 16
      start_fraction: 0.1
  - kind: car
    name: traffic car 2 (silver)
    colour: [0.45, 0.46, 0.47]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 16
      start_fraction: 0.6
  - kind: car
    name: traffic car 3 (black)
    colour: [0.04, 0.04, 0.045]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 16
      start_fraction: 0.85
  - kind: car
    name: traffic car 4 (blue)
    colour: [0.08, 0.12, 0.35]
    motion:
      type: road
      cruise_speed_mps: 10
      start_edge: 10
      start_fraction: 0.5
  - kind: car
    name: traffic car 5 (grey)
    colour: [0.25, 0.25, 0.26]
    motion:
      type: road
      cruise_speed_mps: 8
      start_edge: 19
      start_fraction: 0.5
  - kind: car
    name: traffic car 6 (red)
    colour: [0.45, 0.06, 0.05]
    motion:
      type: road
      cruise_speed_mps: 11
  - kind: car
    name: traffic car 7 (white 2)
    colour: [0.75, 0.74, 0.72]
    motion:
      type: road
      cruise_speed_mps: 12
  - kind: car
    name: traffic car 8 (dark red)
    colour: [0.25, 0.03, 0.03]
    motion:
      type: road
      cruise_speed_mps: 7
controller:
  desired_pitch_rad: -1.153  # hold the start's elevation, -atan(90 / 40)
  max_height_m: 120
success:
  min_lock_fraction: 0.4
# Regression (python -m scenarios.regression --baseline aerial_traffic_90m): in 18 s BACF
# keeps the grey car, ADTrack loses it for 3.9 s from 14.1 s: from higher up the ranking
# turns round (aerial_traffic_50m).
regression:  # baseline: python -m scenarios.regression --baseline aerial_traffic_90m
  resolution: [320, 240]
  duration_s: 18
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: fails
      min_longest_loss_s: 3.4  # measured 3.920 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: holds
      min_lock_fraction: 0.75  # measured 0.804 (seed 0); margin 0.05
      max_longest_loss_s: 0.5  # measured 0.000 s (seed 0); margin 0.5 s
