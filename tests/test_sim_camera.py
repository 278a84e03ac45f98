"""Pinhole intrinsics, camera poses, the gimbal, view/projection matrices, renderer policy."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from sim.camera import (
    CameraConfig,
    CameraPose,
    Gimbal,
    GimbalConfig,
    Intrinsics,
    look_rotation,
    project,
)
from sim.render import (
    choose_renderer,
    depth_to_metres,
    egl_shading,
    projection_matrix,
    view_matrix,
    wants_egl,
)


def quaternion_from_euler_enu(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return np.asarray(p.getQuaternionFromEuler([roll, pitch, yaw]))


def test_intrinsics_from_resolution_and_fov():
    intr = Intrinsics(640, 480, math.radians(90.0))
    assert intr.fx == pytest.approx(320.0)
    assert intr.fy == intr.fx
    assert (intr.cx, intr.cy) == (320.0, 240.0)
    assert intr.vfov_rad == pytest.approx(2 * math.atan(240.0 / 320.0))
    gx, gy = intr.rays
    assert gx[0, 0] == pytest.approx((0.5 - 320.0) / 320.0)
    assert gy[-1, 0] == pytest.approx((479.5 - 240.0) / 320.0)


def test_projection_of_known_points():
    intr = Intrinsics(200, 100, math.radians(60.0))
    pose = CameraPose(look_rotation(0.0, 0.0), np.zeros(3))  # looking east, x forward
    # A point 10 m ahead and 1 m to the right (south) and 0.5 m up.
    uvz = project(np.array([10.0, -1.0, 0.5]), pose, intr)
    assert uvz[2] == pytest.approx(10.0)
    assert uvz[0] == pytest.approx(intr.cx + intr.fx * 1.0 / 10.0)
    assert uvz[1] == pytest.approx(intr.cy - intr.fy * 0.5 / 10.0)
    behind = project(np.array([-5.0, 0.0, 0.0]), pose, intr)
    assert np.isnan(behind[0]) and np.isnan(behind[1])


def test_look_rotation_axes():
    down = look_rotation(0.3, -math.pi / 2)
    np.testing.assert_allclose(down[:, 2], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(down.T @ down, np.eye(3), atol=1e-12)
    level = look_rotation(math.pi / 2, 0.0)  # facing north
    np.testing.assert_allclose(level[:, 0], [1.0, 0.0, 0.0], atol=1e-12)  # right is east
    np.testing.assert_allclose(level[:, 1], [0.0, 0.0, -1.0], atol=1e-12)  # down is down


def test_gimbal_slews_at_its_rate_limit():
    cfg = GimbalConfig(max_pitch_rate_rad_s=1.0, max_yaw_rate_rad_s=2.0, initial_pitch_rad=0.0)
    gimbal = Gimbal(cfg)
    gimbal.set_angles(-1.0, 1.0)
    gimbal.step(0.25)
    assert gimbal.pitch_rad == pytest.approx(-0.25)
    assert gimbal.yaw_rad == pytest.approx(0.5)
    for _ in range(8):
        gimbal.step(0.25)
    assert (gimbal.pitch_rad, gimbal.yaw_rad) == pytest.approx((-1.0, 1.0))
    gimbal.set_angles(-5.0, 0.0)  # beyond the pitch limit
    for _ in range(40):
        gimbal.step(0.25)
    assert gimbal.pitch_rad == pytest.approx(cfg.pitch_limits_rad[0])
    gimbal.set_rates(10.0, 0.0)  # clipped to 1 rad/s
    gimbal.step(0.1)
    assert gimbal.pitch_rad == pytest.approx(cfg.pitch_limits_rad[0] + 0.1)


def test_stabilised_gimbal_ignores_roll_and_pitch_and_pans_right():
    stable = Gimbal(GimbalConfig(initial_pitch_rad=-0.5, initial_yaw_rad=math.pi / 2,
                                 mount_offset_m=(0.0, 0.0, 0.0)))
    rigid = Gimbal(GimbalConfig(initial_pitch_rad=-0.5, initial_yaw_rad=math.pi / 2,
                                mount_offset_m=(0.0, 0.0, 0.0), stabilised=False))
    level = quaternion_from_euler_enu(0.0, 0.0, 0.0)  # heading east
    tilted = quaternion_from_euler_enu(0.3, -0.2, 0.0)
    a = stable.pose(np.zeros(3), level)
    b = stable.pose(np.zeros(3), tilted)
    np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-9)
    # Heading east, pan +90 deg (right): the camera looks south and down.
    forward = a.forward
    assert forward[1] < -0.8 and abs(forward[0]) < 1e-9 and forward[2] < 0
    np.testing.assert_allclose(rigid.pose(np.zeros(3), level).rotation, a.rotation, atol=1e-9)
    assert not np.allclose(rigid.pose(np.zeros(3), tilted).rotation, a.rotation, atol=1e-3)


def test_mount_offset_moves_with_the_body():
    gimbal = Gimbal(GimbalConfig(mount_offset_m=(0.1, 0.0, -0.1)))
    north = quaternion_from_euler_enu(0.0, 0.0, math.pi / 2)
    pose = gimbal.pose(np.array([1.0, 2.0, 3.0]), north)
    np.testing.assert_allclose(pose.position, [1.0, 2.1, 2.9], atol=1e-9)


def test_view_and_projection_matrices_match_pybullet():
    intr = Intrinsics(320, 240, math.radians(70.0))
    pose = CameraPose(look_rotation(0.7, -0.6), np.array([3.0, -2.0, 15.0]))
    ours = np.array(view_matrix(pose))
    up = -pose.rotation[:, 1]
    theirs = np.array(p.computeViewMatrix(pose.position.tolist(),
                                          (pose.position + pose.forward).tolist(), up.tolist()))
    np.testing.assert_allclose(ours, theirs, atol=1e-5)
    proj = np.array(projection_matrix(intr, 0.1, 500.0))
    ref = np.array(p.computeProjectionMatrixFOV(math.degrees(intr.vfov_rad), 320 / 240, 0.1,
                                                500.0))
    np.testing.assert_allclose(proj, ref, rtol=1e-5, atol=1e-6)


def test_depth_buffer_conversion_inverts_the_projection():
    near, far = 0.1, 500.0
    z = np.array([0.1, 1.0, 37.5, 120.0])
    ndc = (far + near) / (far - near) - 2 * far * near / ((far - near) * z)
    buffer = (0.5 * ndc + 0.5).astype(np.float32)  # PyBullet returns a float32 buffer
    np.testing.assert_allclose(depth_to_metres(buffer, near, far), z, rtol=2e-4)


def test_egl_shading_model_is_continuous_where_lit():
    x = np.array([0.0, 0.5, 1.0, -1.0])
    np.testing.assert_allclose(egl_shading(x), [0.75, 0.875, 1.0, 0.5], rtol=1e-6)


def test_renderer_policy():
    assert choose_renderer("auto", 320, 240, egl_loaded=False) == "tiny"
    assert choose_renderer("auto", 640, 480, egl_loaded=True) == "egl"
    assert choose_renderer("auto", 640, 480, egl_loaded=False) == "tiny"
    assert wants_egl("auto", 640, 480) and not wants_egl("auto", 320, 240)
    assert not wants_egl("auto", 1280, 960)  # EGL is never asked for more than 1024x768
    with pytest.raises(ValueError, match="1024x768"):
        choose_renderer("egl", 1280, 960, egl_loaded=True)
    with pytest.raises(ValueError, match="not loaded"):
        choose_renderer("egl", 640, 480, egl_loaded=False)
    with pytest.raises(ValueError, match="EGL plugin is loaded"):
        choose_renderer("tiny", 320, 240, egl_loaded=True)


def test_renderer_policy_prefers_opengl_where_it_starts():
    # "auto" takes OpenGL at any size when a context can be made, and then never asks
    # for the EGL plugin; an explicit choice is kept.
    for size in ((160, 120), (640, 480), (1280, 960)):
        assert choose_renderer("auto", *size, egl_loaded=False, gl_available=True) == "gl"
        assert not wants_egl("auto", *size, gl_available=True)
    assert choose_renderer("tiny", 320, 240, egl_loaded=False, gl_available=True) == "tiny"
    assert choose_renderer("gl", 320, 240, egl_loaded=False, gl_available=True) == "gl"
    with pytest.raises(ValueError, match="OpenGL over EGL is unavailable"):
        choose_renderer("gl", 320, 240, egl_loaded=False, gl_available=False)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"width": 1}, "width"), ({"hfov_rad": 4.0}, "hfov_rad"), ({"near_m": 0.0}, "near_m"),
     ({"far_m": 0.05}, "far_m"), ({"renderer": "opengl"}, "renderer")],
)
def test_camera_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CameraConfig(**kwargs)


def test_gimbal_config_rejects_bad_values():
    with pytest.raises(ValueError, match="max_yaw_rate_rad_s"):
        GimbalConfig(max_yaw_rate_rad_s=0.0)
    with pytest.raises(ValueError, match="pitch_limits_rad"):
        GimbalConfig(pitch_limits_rad=(0.5, -0.5))
