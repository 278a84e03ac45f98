"""The privileged mode's fast paths against their references: drone, wind, targets, light."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pybullet as p
from test_envs_loop import straight_car_config

from envs.drone_kernel import DroneIntegrator
from envs.night_pursuit import NightPursuitEnv
from envs.tracker_model import light_level_lux
from scenarios.runner import RunOptions, configured_scenario
from sim.control import VelocitySetpoint
from sim.lights import SpotLight, light_row
from sim.movers import EvasiveFlyer
from sim.target_specs import EvasiveFlight, RoadMotion, TargetSpec, WaypointMotion
from sim.targets import STROBE_ON_S, STROBE_PERIOD_S, FrameSteps
from sim.wind import WindConfig
from sim.world import World

GUSTY = WindConfig(mean_mps=(2.0, -1.0, 0.0), gust_sigma_mps=(1.5, 1.5, 0.5))
#: Setpoints flown for 1 s each: cruise, a hard reversal with climb and yaw (the tilt,
#: rate and mixer limits saturate), a fast dash turning the other way.
SETPOINTS = (VelocitySetpoint(3.0, 1.0, -0.5, 0.3), VelocitySetpoint(-6.0, 5.0, 2.0, -1.5),
             VelocitySetpoint(12.0, 0.0, 0.0, 1.0))


def test_wind_steps_are_the_steps_one_by_one():
    world_a = World(replace(straight_car_config().world, wind=GUSTY), seed=3)
    world_b = World(replace(straight_car_config().world, wind=GUSTY), seed=3)
    try:
        one_by_one = np.array([world_a.wind.step() for _ in range(25)])
        assert np.array_equal(world_b.wind.steps(25), one_by_one)
        assert np.array_equal(world_b.wind.velocity, world_a.wind.velocity)
    finally:
        world_a.close()
        world_b.close()


def test_integrator_flies_pybullets_trajectory_to_round_off():
    # 10 s (2,400 steps) with gusts and saturating manoeuvres. The kernel does Bullet's
    # floating-base arithmetic, so only the order of operations inside Bullet's solve
    # differs (measured: 2e-13 m after 10 s); the bounds, a nanometre and a nanometre
    # per second, leave room for other compilers and are 10^8 times below the drone's size.
    world = World(replace(straight_car_config().world, wind=GUSTY), seed=1)
    try:
        drone, wind = world.drone, world.wind
        integrator = DroneIntegrator(world.config.quadrotor, world.config.controller, world.dt)
        integrator.load(drone)
        gusts = copy.deepcopy(wind)
        reference = []
        for k in range(2400):
            drone.set_velocity_setpoint(SETPOINTS[(k // 240) % 3])
            drone.apply_forces(wind.step())
            p.stepSimulation(physicsClientId=world.client)
            reference.append(np.concatenate(drone.body_state()))
        flown = []
        for k in range(0, 2400, 10):
            integrator.fly(SETPOINTS[(k // 240) % 3], gusts.steps(10))
            flown.append(integrator.body)
        reference = np.array(reference)[9::10]
        flown = np.array(flown)
        assert np.abs(flown[:, 0:3] - reference[:, 0:3]).max() < 1e-9
        assert np.abs(flown[:, 3:7] - reference[:, 3:7]).max() < 1e-12
        assert np.abs(flown[:, 7:13] - reference[:, 7:13]).max() < 1e-9
        assert np.abs(integrator.motor_speeds - drone.motor_speeds).max() < 1e-9
        travelled = np.linalg.norm(reference[-1, 0:3] - reference[0, 0:3])
        assert travelled > 20.0  # it did fly the manoeuvres
    finally:
        world.close()


def test_privileged_mode_crashes_into_the_ground_when_the_full_loop_does():
    # the privileged mode has no contact response: it finds the crash by a contact query
    # at the frame's end, as the full loop reads PyBullet's contacts after its last step
    cfg = straight_car_config(pitch_rad=-math.atan2(1.5, 15.0))
    low = replace(cfg, world=replace(cfg.world, drone_start=replace(cfg.world.drone_start,
                                                                    height_m=1.5)))
    ends = []
    for source in ("tracker", "model"):
        env = NightPursuitEnv(low, tracker=None if source == "tracker" else "adtrack",
                              observation_source=source)
        try:
            env.reset(seed=0)
            for frame in range(100):  # noqa: B007 (the frame it ended on)
                _, _, terminated, _, info = env.step(np.array([0, 0, 1, 0], np.float32))
                if terminated:
                    break
            ends.append((frame, info["crashed"]))
        finally:
            env.close()
    (full_frame, full_crash), (fast_frame, fast_crash) = ends
    assert full_crash and fast_crash
    assert abs(full_frame - fast_frame) <= 1


def test_compiled_target_steps_are_the_python_steps_bit_for_bit():
    # road drivers (routes planned on the way: the compiled steps stop for planning), a
    # looping waypoint path with unequal speeds and an evasive drone, 40 s in frames of 9
    # and 10 steps: Python steps, each target's step_many, and FrameSteps (the path
    # followers in one call) give the same states, every frame
    base = straight_car_config().world
    loop = WaypointMotion(((30.0, -20.0, 0.0), (30.0, 20.0, 0.0), (44.0, 20.0, 0.0)),
                          (6.0, 11.0, 3.0), loop=True)
    config = replace(base, target=TargetSpec("car", RoadMotion(), name="driver"),
                     distractors=(TargetSpec("car", RoadMotion(cruise_speed_mps=14.0),
                                             name="fast"),
                                  TargetSpec("pedestrian", loop, name="walker"),
                                  TargetSpec("drone", EvasiveFlight(start=(0.0, 40.0, 12.0)),
                                             name="flyer")))
    one, many, batch = (World(config, seed=7) for _ in range(3))
    try:
        frame_steps = FrameSteps(batch.targets)
        rng = np.random.default_rng(0)
        for frame in range(1000):
            steps = 9 + frame % 2
            chasers = rng.uniform(-50.0, 50.0, (steps, 3))
            for a, b in zip(one.targets, many.targets, strict=True):
                for chaser in chasers:
                    a.step(one.dt, chaser, place=False)
                b.step_many(many.dt, chasers)
            frame_steps.step(batch.dt, chasers)
            for a, b, c in zip(one.targets, many.targets, batch.targets, strict=True):
                assert a.mover.compiled and b.time_s == a.time_s == c.time_s
                for name in ("position", "velocity", "acceleration"):
                    expected = getattr(a.state, name)
                    assert np.array_equal(getattr(b.state, name), expected), name
                    assert np.array_equal(getattr(c.state, name), expected), name
                assert a.state.yaw == b.state.yaw == c.state.yaw
                assert np.array_equal(a.acceleration, b.acceleration)
                assert np.array_equal(a.acceleration, c.acceleration)
        assert len(one.targets[0].mover.route) > 5  # it planned new roads on the way
    finally:
        one.close()
        many.close()
        batch.close()


def test_compiled_evasive_flight_is_the_python_steps_bit_for_bit():
    # the evasive drone among the dusk scenario's buildings, chased from within 30 m (its
    # evade radius is 20 m: it flees with jinks and wanders in turn), 1,000 frames of 9 and
    # 10 steps: the same draws from its generator, the same states
    config = configured_scenario(RunOptions(scenario="evasive_drone_dusk")).loop_config().world
    one, many = World(config, seed=7), World(config, seed=7)
    try:
        a, b = one.targets[0], many.targets[0]
        assert isinstance(a.mover, EvasiveFlyer) and len(a.mover.obstacles.obstacles) > 0
        rng = np.random.default_rng(0)
        fled = wandered = 0
        for frame in range(1000):
            chasers = a.state.position + rng.uniform(-30.0, 30.0, (9 + frame % 2, 3))
            for chaser in chasers:
                a.step(one.dt, chaser, place=False)
                near = np.linalg.norm(chaser[:2] - a.state.position[:2]) < 20.0
                fled, wandered = fled + near, wandered + (not near)
            b.step_many(many.dt, chasers)
            assert b.time_s == a.time_s and b.state.yaw == a.state.yaw
            for name in ("position", "velocity", "acceleration"):
                assert np.array_equal(getattr(a.state, name), getattr(b.state, name)), name
            assert np.array_equal(a.acceleration, b.acceleration)
        for chaser in a.state.position + rng.uniform(-30.0, 30.0, (50, 3)):  # then in Python:
            a.step(one.dt, chaser, place=False)  # the flyers' own state (heading, jinks,
            b.step(many.dt, chaser, place=False)  # generator) was carried over alike
            assert np.array_equal(a.state.position, b.state.position)
        assert fled > 1000 and wandered > 1000
    finally:
        one.close()
        many.close()


def formula_lux(world: World, point: np.ndarray, exposure_s: float) -> float:
    """I f / d^2 per light object (f: the spotlight's smoothstep cone factor), one light at
    a time with a @ b dots, after the ambient sky and the sun.
    """
    expected = world.ambient.illuminance_lux + (
        world.sun.illuminance_lux if world.sun is not None else 0.0)
    for light in world.lights(exposure_s=exposure_s):
        offset = point - np.asarray(light.position)
        d2 = max(float(offset @ offset), 1e-4)
        factor = 1.0
        if isinstance(light, SpotLight):
            cos = float(offset @ np.asarray(light.direction)) / math.sqrt(d2)
            lo, hi = math.cos(light.outer_angle_rad), math.cos(light.inner_angle_rad)
            t = min(max((cos - lo) / (hi - lo), 0.0), 1.0)
            factor = t * t * (3.0 - 2.0 * t)
        expected += light.intensity_cd * factor / d2
    return expected


def test_light_level_is_the_sum_over_lights_of_the_documented_formula():
    # the documented formula against the batched function, on the shipped urban night
    # (street lamps, headlights, tail lights) at several points: bit for bit
    world = World(configured_scenario(RunOptions(scenario="urban_night_car")).loop_config()
                  .world, seed=2)
    try:
        lights = world.lights(exposure_s=0.02)
        assert any(isinstance(light, SpotLight) for light in lights) and len(lights) > 10
        for point in np.random.default_rng(1).uniform((-60, -60, 0), (60, 60, 10), (40, 3)):
            assert light_level_lux(world, point, 0.02) == formula_lux(world, point, 0.02)
    finally:
        world.close()


def test_cached_light_rows_are_the_rows_of_the_light_objects_bit_for_bit():
    # World.light_rows (one array updated in place) against light_row of every World.lights
    # object, and World.illuminance_lux against the formula, while the world steps:
    # street lamps, flickering lamps, headlights and brake lights, drone nav lights and the
    # strobe (a row of intensity 0 while off, absent from lights()), the drone spotlight
    dark_seen = set()
    for name in ("aerial_traffic_50m", "lamp_flicker_glare", "evasive_drone_dusk",
                 "moonless_spotlight"):
        config = configured_scenario(RunOptions(scenario=name)).loop_config().world
        assert (config.drone_spotlight is not None) == (name == "moonless_spotlight")
        world = World(config, seed=2)
        try:
            points = np.random.default_rng(3).uniform((-40, -40, 0), (40, 40, 10), (5, 3))
            for step in range(300):
                world.step()
                if step % 7:
                    continue
                rows = world.light_rows(0.02)
                assert rows is world.light_rows(0.02)  # the cached array
                expected = np.array([light_row(light) for light in world.lights(0.02)])
                dark = sum(t.kind == "drone" and t.spec.lights_on
                           and t.time_s % STROBE_PERIOD_S >= STROBE_ON_S for t in world.targets)
                assert len(rows) == len(expected) + dark  # only dark strobes are extra
                np.testing.assert_array_equal(rows[rows[:, 3] != 0.0],
                                              expected[expected[:, 3] != 0.0])
                assert (rows[:, 3] == 0.0).sum() == (expected[:, 3] == 0.0).sum() + dark
                dark_seen.add(dark > 0)
                for point in points:
                    assert world.illuminance_lux(point, 0.02) == formula_lux(world, point, 0.02)
        finally:
            world.close()
    assert dark_seen == {True, False}  # strobes seen off and on
