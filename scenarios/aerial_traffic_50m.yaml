# UAVDark135 / DarkTrack2021 style: a drone 50 m above the street (58 m slant range,
# 59 deg down) with the zoom at 45 deg horizontal field of view, following one car
# among eight other cars with head- and tail lights, the preset's two cars and two
# pedestrians, under sodium lamps, lit windows and shop signs. Pinhole size of the car
# (4.5 x 1.8 x 1.48 m) at the start: 1.8 m * fx / 58.3 m = 12 px across and
# (4.5 sin 59 + 1.48 cos 59) m * fx / 58.3 m = 31 px along, fx = 160 / tan(22.5 deg)
# = 386 px (tests/test_scenarios_high_altitude.py checks the box at the start).
description: Target car among evening traffic seen from 50 m up and 30 m behind with a 45 deg zoom (a box of about 12 x 31 px at 320x240)
seed: 0
duration_s: 20
world:
  preset: urban_night
camera:
  hfov_deg: 45
drone:
  distance_m: 30
  height_m: 50
# Traffic: three cars on the target's road at its speed (those in its lane keep their
# gaps), one on each crossing road at the ends of it, three anywhere; about
# 3.7 other targets in view per frame over the first 6 s with ADTrack + IBVS.
targets:
  - kind: car
    name: target car
    colour: [0.55, 0.55, 0.56]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 9  # the north-south road x = -35 m, 30 % along it
      start_fraction: 0.3
  - kind: car
    name: traffic car 1 (white)
    colour: [0.7, 0.7, 0.68]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 9
      start_fraction: 0.1
  - kind: car
    name: traffic car 2 (silver)
    colour: [0.45, 0.46, 0.47]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 9
      start_fraction: 0.6
  - kind: car
    name: traffic car 3 (black)
    colour: [0.04, 0.04, 0.045]
    motion:
      type: road
      cruise_speed_mps: 9
      start_edge: 9
      start_fraction: 0.85
  - kind: car
    name: traffic car 4 (blue)
    colour: [0.08, 0.12, 0.35]
    motion:
      type: road
      cruise_speed_mps: 10
      start_edge: 3
      start_fraction: 0.5
  - kind: car
    name: traffic car 5 (grey)
    colour: [0.25, 0.25, 0.26]
    motion:
      type: road
      cruise_speed_mps: 8
      start_edge: 5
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
  desired_pitch_rad: -1.030  # hold the start's elevation, -atan(50 / 30)
  max_height_m: 80
success:
  min_lock_fraction: 0.4
# Regression (python -m scenarios.regression --baseline aerial_traffic_50m): in 18 s ADTrack
# keeps the car (one 0.8 s loss), BACF loses it for 3.5 s from 14.6 s (in a full 20 s run
# ADTrack first lost it at 17.0 s).
regression:  # baseline: python -m scenarios.regression --baseline aerial_traffic_50m
  resolution: [320, 240]
  duration_s: 18
  seeds: [0]
  expect:
    - tracker: adtrack
      outcome: holds
      min_lock_fraction: 0.75  # measured 0.807 (seed 0); margin 0.05
      max_longest_loss_s: 1.3  # measured 0.800 s (seed 0); margin 0.5 s
    - tracker: bacf
      outcome: fails
      min_longest_loss_s: 2.9  # measured 3.480 s (seed 0); margin 0.5 s
