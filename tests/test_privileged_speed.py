"""The privileged mode's scalar fast paths give what the general code they replaced gives."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from envs.loss import TrackStatus
from envs.night_pursuit import NightPursuitEnv, _mean_square_change
from envs.privileged import CONTACT_REACH_MARGIN_M
from envs.servo import ServoInput
from sim.control import VelocitySetpoint
from sim.groundtruth import OrientedBox, ground_truth, unshadowed_illuminance
from sim.quadrotor import rotation_from_quaternion


@pytest.mark.parametrize("size", [4, 6])
def test_mean_square_change_is_numpys_mean_bit_for_bit(size):
    rng = np.random.default_rng(size)
    for _ in range(20000):
        scale = rng.choice([1e-3, 1.0, 1e3], size)
        a, b = rng.uniform(-1.0, 1.0, size) * scale, rng.uniform(-1.0, 1.0, size) * scale
        assert _mean_square_change(a, b) == float(np.mean((a - b) ** 2))
    assert _mean_square_change(np.ones(4), np.zeros(4)) == 1.0


def test_servo_input_keeps_floats_and_checks_the_rest():
    box = np.array([10.0, 20.0, 5.0, 4.0])
    m = ServoInput(box, TrackStatus.TRACKING, -0.5, 0.25, 12.0, 1.0)
    assert (m.gimbal_pitch_rad, m.gimbal_yaw_rad, m.height_m, m.heading_rad) == \
        (-0.5, 0.25, 12.0, 1.0)
    # ints and numpy scalars are made floats, as the field check does
    m = ServoInput(box, TrackStatus.TRACKING, np.float32(-0.5), 0, np.float64(12.0))
    assert all(type(v) is float for v in (m.gimbal_pitch_rad, m.gimbal_yaw_rad, m.height_m))
    assert m.gimbal_pitch_rad == -0.5 and m.height_m == 12.0
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match=r"ServoInput\.height_m"):
            ServoInput(box, TrackStatus.TRACKING, -0.5, 0.0, bad)
        with pytest.raises(ValueError, match=r"ServoInput\.box"):
            ServoInput(np.array([10.0, bad, 5.0, 4.0]), TrackStatus.TRACKING, -0.5, 0.0, 1.0)
    with pytest.raises(TypeError, match=r"ServoInput\.heading_rad"):
        ServoInput(box, TrackStatus.TRACKING, -0.5, 0.0, 1.0, "north")


def test_unshadowed_illuminance_of_hand_computed_lights():
    # a 100 cd point light 10 m away gives 1 lux; a spotlight aimed at the point gives
    # I / d^2, one aimed 90 degrees away none, one at the middle of its cone's edge
    # (cos a halfway between cos outer and cos inner) half of it: smoothstep(1/2) = 1/2
    point = np.zeros(3)
    inner, outer = math.radians(10.0), math.radians(30.0)
    half = math.acos(0.5 * (math.cos(inner) + math.cos(outer)))
    rows = np.array([
        (10.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, math.nan, math.nan),
        (0.0, 0.0, 5.0, 400.0, 0.0, 0.0, -1.0, math.cos(outer), math.cos(inner)),
        (0.0, 5.0, 0.0, 400.0, 1.0, 0.0, 0.0, math.cos(outer), math.cos(inner)),
        (0.0, -4.0, 0.0, 160.0, math.sin(half), 1.0 * math.cos(half), 0.0, math.cos(outer),
         math.cos(inner)),
    ])
    assert unshadowed_illuminance(point, rows[:1], 0.5) == pytest.approx(1.5, rel=1e-15)
    assert unshadowed_illuminance(point, rows[1:2], 0.0) == pytest.approx(16.0, rel=1e-15)
    assert unshadowed_illuminance(point, rows[2:3], 0.0) == 0.0
    assert unshadowed_illuminance(point, rows[3:4], 0.0) == pytest.approx(5.0, rel=1e-12)
    # a light at the point itself: d^2 floored at 1e-4 m^2
    on_top = np.array([(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, math.nan, math.nan)])
    assert unshadowed_illuminance(point, on_top, 0.0) == pytest.approx(1e4)


def test_the_privileged_frames_truth_is_the_plain_functions_in_a_live_episode():
    # aerial traffic: 13 targets, distractors in and out of view; every frame's compiled
    # truth against ground_truth at the gimbal camera's pose (Gimbal.pose_in) and the
    # distractors' visible boxes against the projected box clipped to the image
    env = NightPursuitEnv("aerial_traffic_50m", resolution=(160, 120),
                          observation_source="model")
    try:
        env.reset(seed=4)
        session, world = env.loop.session, env.loop.world
        intr = session.camera.intrinsics
        seen = 0
        for _ in range(60):
            env.step(env.servo_action())
            frame = env.loop.last
            pose = session.camera.pose_in(world)
            for i, target in enumerate(world.targets):
                box = OrientedBox(target.position, rotation_from_quaternion(target.quaternion),
                                  target.half_extents)
                expected = ground_truth(None, box, pose, intr, None)
                if i == 0:
                    truth = frame.truth
                    np.testing.assert_allclose(truth.projected_box, expected.projected_box,
                                               rtol=1e-12, atol=1e-9)
                    assert truth.distance_m == pytest.approx(expected.distance_m, rel=1e-12)
                    assert truth.in_frame_fraction == pytest.approx(
                        expected.in_frame_fraction, rel=1e-12, abs=1e-12)
                    continue
                if math.isnan(expected.projected_box[0]):  # wholly behind the camera
                    assert session.distractor_boxes[i - 1] is None
                    continue
                x, y, w, h = expected.projected_box
                x0, y0 = max(x, 0.0), max(y, 0.0)
                x1, y1 = min(x + w, intr.width), min(y + h, intr.height)
                visible = session.distractor_boxes[i - 1]
                if not (x1 > x0 and y1 > y0):
                    assert visible is None
                else:
                    seen += 1
                    np.testing.assert_allclose(visible, (x0, y0, x1 - x0, y1 - y0),
                                               rtol=1e-12, atol=1e-9)
        assert seen > 60  # distractors were in view
    finally:
        env.close()


def test_velocity_setpoint_keeps_floats_and_checks_the_rest():
    setpoint = VelocitySetpoint(1.5, -0.5, 0.25, 0.1)
    assert (setpoint.vx_forward, setpoint.vy_right, setpoint.vz_down, setpoint.yaw_rate) == \
        (1.5, -0.5, 0.25, 0.1)
    setpoint = VelocitySetpoint(np.float32(1.5), 2, np.float64(0.25))
    assert all(type(v) is float for v in (setpoint.vx_forward, setpoint.vy_right,
                                          setpoint.vz_down, setpoint.yaw_rate))
    assert (setpoint.vx_forward, setpoint.vy_right) == (1.5, 2.0)
    for bad in (math.nan, -math.inf):
        with pytest.raises(ValueError, match=r"VelocitySetpoint\.yaw_rate"):
            VelocitySetpoint(0.0, 0.0, 0.0, bad)
    with pytest.raises(TypeError, match=r"VelocitySetpoint\.vz_down"):
        VelocitySetpoint(0.0, 0.0, "down")


def test_bodies_left_unplaced_are_out_of_the_drones_reach_and_quaternions_are_fresh():
    # privileged frames place only the target bodies the drone could touch: every body not
    # at its target's pose is, at its pose and the target's, farther from the drone than
    # the two bounding spheres plus CONTACT_REACH_MARGIN_M (so the contact query sees what
    # placing all would); the cached Target.quaternion equals a fresh computation
    for name, seed in (("aerial_traffic_50m", 4), ("evasive_drone_dusk", 1)):
        env = NightPursuitEnv(name, resolution=(160, 120), observation_source="model")
        try:
            env.reset(seed=seed)
            world = env.loop.world
            drone_radius = math.hypot(*world.config.quadrotor.half_extents_m)
            stale = 0
            for _ in range(90):
                env.step(env.servo_action())
                drone = np.asarray(p.getBasePositionAndOrientation(
                    world.drone.body_id, physicsClientId=world.client)[0])
                for target in world.targets:
                    cached = target.quaternion
                    target._quaternion_key = None
                    assert target.quaternion == cached
                    body = np.asarray(p.getBasePositionAndOrientation(
                        target.body_id, physicsClientId=world.client)[0])
                    if np.allclose(body, target.position, rtol=0.0, atol=1e-9):
                        continue
                    stale += 1
                    reach = (np.linalg.norm(target.half_extents) + drone_radius
                             + CONTACT_REACH_MARGIN_M)
                    assert np.linalg.norm(body - drone) >= reach
                    assert np.linalg.norm(target.position - drone) >= reach
            assert stale > 0  # bodies were left unplaced
        finally:
            env.close()
