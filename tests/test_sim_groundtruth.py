"""Rendering and ground truth on a minimal PyBullet scene: a ground slab and boxes."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from sim import glrender
from sim.camera import CameraPose, Gimbal, GimbalConfig, Intrinsics, look_rotation, project
from sim.groundtruth import (
    OrientedBox,
    camera_pose_of,
    clipped_projection,
    frame_truths,
    geometry_truth,
    ground_truth,
    mask_box,
    target_masks,
)
from sim.quadrotor import rotation_from_quaternion
from sim.render import load_egl, render_view

INTR = Intrinsics(320, 240, math.radians(60.0))
NEAR, FAR = 0.1, 300.0
TARGET_HALF = (2.0, 1.0, 0.7)
TARGET_COLOUR = (0.6, 0.2, 0.1)
GROUND_COLOUR = (0.3, 0.3, 0.3)


def add_box(client: int, half, position, yaw: float, colour) -> int:
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=[*colour, 1.0],
                                 physicsClientId=client)
    return p.createMultiBody(0.0, -1, visual, basePosition=list(position),
                             baseOrientation=p.getQuaternionFromEuler([0.0, 0.0, yaw]),
                             physicsClientId=client)


def build_scene(client: int) -> int:
    add_box(client, (60.0, 60.0, 0.05), (0.0, 0.0, -0.05), 0.0, GROUND_COLOUR)
    return add_box(client, TARGET_HALF, (5.0, 3.0, 0.7), 0.4, TARGET_COLOUR)


def look_at(eye, target) -> CameraPose:
    d = np.asarray(target, float) - np.asarray(eye, float)
    heading = math.atan2(d[1], d[0])
    pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
    return CameraPose(look_rotation(heading, pitch), np.asarray(eye, float))


def target_box(client: int, body: int) -> OrientedBox:
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    return OrientedBox(np.asarray(pos), rotation_from_quaternion(quat), np.asarray(TARGET_HALF))


needs_gl = pytest.mark.skipif(not glrender.available(),
                              reason="no OpenGL context over EGL on this machine")
RENDERERS = ["tiny", pytest.param("gl", marks=needs_gl)]


def render(client: int, pose: CameraPose, renderer: str):
    """Render through PyBullet ("tiny") or the OpenGL G-buffer ("gl")."""
    if renderer == "gl":
        return glrender.GLRenderer(client, INTR.width, INTR.height).render(pose, INTR, NEAR, FAR)
    return render_view(client, pose, INTR, NEAR, FAR, renderer)


@pytest.fixture(scope="module")
def scene():
    client = p.connect(p.DIRECT)
    body = build_scene(client)
    yield client, body
    p.disconnect(client)


@pytest.mark.parametrize("renderer", RENDERERS)
def test_renderer_returns_albedo_and_metric_depth(scene, renderer):
    client, body = scene
    pose = look_at((-12.0, -6.0, 14.0), (5.0, 3.0, 0.7))
    buffers = render(client, pose, renderer)
    mask = buffers.body_ids == body
    assert mask.sum() > 500
    np.testing.assert_allclose(buffers.albedo[:, mask].mean(axis=1), TARGET_COLOUR, atol=1 / 255)
    ground = buffers.body_ids == 0
    np.testing.assert_allclose(buffers.albedo[:, ground].mean(axis=1), GROUND_COLOUR,
                               atol=1 / 255)
    # Ground depth against the analytic ray / plane (z = 0) intersection.
    gx, gy = INTR.rays
    rays = np.stack([gx, gy, np.ones_like(gx)], axis=-1) @ pose.rotation.T
    depth_plane = -pose.position[2] / rays[..., 2]
    interior = ground & (np.abs(depth_plane) < 100)
    np.testing.assert_allclose(buffers.depth_m[interior], depth_plane[interior], rtol=2e-3)
    # Reconstructed normals of the ground point up.
    up = pose.rotation.T @ np.array([0.0, 0.0, 1.0])
    normals = buffers.geometry.normal[:, interior].T
    assert np.median(normals @ up) > 0.999


@pytest.mark.parametrize("renderer", RENDERERS)
def test_box_projects_where_the_pinhole_model_says(scene, renderer):
    client, body = scene
    for eye in [(-12.0, -6.0, 14.0), (20.0, 15.0, 9.0), (5.0, 3.0, 30.0)]:
        pose = look_at(eye, (5.0, 3.0, 0.7))
        buffers = render(client, pose, renderer)
        box = target_box(client, body)
        uv = project(box.corners(), pose, INTR)[:, :2]
        analytic = (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())
        x, y, w, h = mask_box(buffers.body_ids == body)
        rendered = (x, y, x + w, y + h)
        np.testing.assert_allclose(rendered, analytic, atol=1.0)
        truth = ground_truth(buffers.body_ids == body, box, pose, INTR, buffers.depth_m)
        assert truth.in_frame and truth.visible
        px, py, pw, ph = truth.projected_box
        np.testing.assert_allclose((px, py, px + pw, py + ph), analytic, atol=1e-6)
        assert truth.visibility == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("renderer", RENDERERS)
def test_occluder_lowers_visibility_and_the_visible_box(renderer):
    client = p.connect(p.DIRECT)
    try:
        body = build_scene(client)
        pose = look_at((5.0, -15.0, 3.0), (5.0, 3.0, 0.7))
        box = target_box(client, body)
        gl = glrender.GLRenderer(client, INTR.width, INTR.height) if renderer == "gl" else None
        clear = gl.render(pose, INTR, NEAR, FAR) if gl else render(client, pose, renderer)
        full = ground_truth(clear.body_ids == body, box, pose, INTR, clear.depth_m)
        # A wall hiding the right half of the target as seen from the camera.
        add_box(client, (3.0, 0.2, 3.0), (8.0, -5.0, 3.0), 0.0, (0.5, 0.5, 0.5))
        # The same OpenGL renderer picks up the body added since its last frame.
        hidden = gl.render(pose, INTR, NEAR, FAR) if gl else render(client, pose, renderer)
        part = ground_truth(hidden.body_ids == body, box, pose, INTR, hidden.depth_m)
        assert full.visibility == pytest.approx(1.0, abs=0.05)
        seen = (hidden.body_ids == body).sum() / (clear.body_ids == body).sum()
        assert 0.1 < part.visibility < 0.9
        assert part.visibility == pytest.approx(seen, abs=0.1)
        assert part.visible_box[2] < full.visible_box[2]
        assert part.projected_box == full.projected_box
    finally:
        p.disconnect(client)


def test_target_out_of_view_gives_nan_not_a_crash(scene):
    client, body = scene
    pose = look_at((-12.0, -6.0, 14.0), (-40.0, -30.0, 0.0))  # looking away
    buffers = render_view(client, pose, INTR, NEAR, FAR, "tiny")
    truth = ground_truth(buffers.body_ids == body, target_box(client, body), pose, INTR,
                         buffers.depth_m)
    assert not truth.visible and not truth.in_frame
    assert all(math.isnan(v) for v in truth.visible_box)
    assert truth.visibility == 0.0
    behind = look_at((30.0, 20.0, 1.0), (60.0, 40.0, 1.0))
    truth = ground_truth(np.zeros((INTR.height, INTR.width), bool), target_box(client, body),
                         behind, INTR, np.full((INTR.height, INTR.width), FAR, np.float32))
    assert all(math.isnan(v) for v in truth.projected_box)
    assert math.isnan(truth.centre_px[0])


def test_egl_albedo_matches_tinyrenderer_when_the_plugin_loads(scene):
    client, body = scene
    pose = look_at((-12.0, -6.0, 14.0), (5.0, 3.0, 0.7))
    tiny = render_view(client, pose, INTR, NEAR, FAR, "tiny")
    egl_client = p.connect(p.DIRECT)
    try:
        if load_egl(egl_client) is None:
            pytest.skip("EGL renderer plugin not available")
        egl_body = build_scene(egl_client)
        egl = render_view(egl_client, pose, INTR, NEAR, FAR, "egl")
        both = (egl.body_ids == egl_body) & (tiny.body_ids == body)
        assert both.sum() > 0.9 * (tiny.body_ids == body).sum()
        ratio = np.median(egl.albedo[:, both], axis=1) / np.asarray(TARGET_COLOUR)
        np.testing.assert_allclose(ratio, 1.0, atol=0.08)
        np.testing.assert_allclose(egl.depth_m[both], tiny.depth_m[both], rtol=0.01)
    finally:
        p.disconnect(egl_client)


@needs_gl
def test_opengl_buffers_agree_with_tinyrenderer_and_are_repeatable(scene):
    client, body = scene
    pose = look_at((-12.0, -6.0, 14.0), (5.0, 3.0, 0.7))
    tiny = render_view(client, pose, INTR, NEAR, FAR, "tiny")
    gl = glrender.GLRenderer(client, INTR.width, INTR.height)
    first, second = gl.render(pose, INTR, NEAR, FAR), gl.render(pose, INTR, NEAR, FAR)
    for a, b in ((first.albedo, second.albedo), (first.depth_m, second.depth_m),
                 (first.segmentation, second.segmentation),
                 (first.geometry.normal, second.geometry.normal)):
        np.testing.assert_array_equal(a, b)
    # The same pixels show the same bodies (but along edges, where the two sample
    # half a pixel apart), at the same depth to float precision.
    same = first.segmentation == tiny.segmentation
    assert same.mean() > 0.99
    np.testing.assert_allclose(first.depth_m[same], tiny.depth_m[same], rtol=1e-4)
    # Mesh normals are exact: the box's top face points up, its sides are horizontal.
    up = pose.rotation.T @ np.array([0.0, 0.0, 1.0])
    ground = first.body_ids == 0
    np.testing.assert_allclose(first.geometry.normal[:, ground].T @ up, 1.0, atol=1e-5)
    on_box = first.body_ids == body
    cos_up = first.geometry.normal[:, on_box].T @ up
    assert np.all((np.abs(cos_up) < 1e-4) | (np.abs(cos_up - 1.0) < 1e-4))
    # Positions lie on the pixel rays at the rendered depth.
    gx, gy = INTR.rays
    np.testing.assert_allclose(first.geometry.position[0], gx * first.depth_m, rtol=1e-6)
    np.testing.assert_allclose(first.geometry.position[1], gy * first.depth_m, rtol=1e-6)
    assert np.all(first.depth_m[first.sky] == np.float32(FAR))


def test_target_at_the_image_edge_is_partly_in_frame(scene):
    client, body = scene
    eye = np.array([-12.0, -6.0, 14.0])
    centre = np.array([5.0, 3.0, 0.7])
    box = target_box(client, body)
    base = look_at(eye, centre)
    # Turn the camera until the box centre sits on the right image border.
    for heading_offset in np.linspace(0.0, 1.2, 241):
        d = centre - eye
        heading = math.atan2(d[1], d[0]) + heading_offset
        pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
        pose = CameraPose(look_rotation(heading, pitch), eye)
        if project(centre, pose, INTR)[0] >= INTR.width:
            break
    assert project(centre, base, INTR)[0] < INTR.width
    buffers = render_view(client, pose, INTR, NEAR, FAR, "tiny")
    truth = ground_truth(buffers.body_ids == body, box, pose, INTR, buffers.depth_m)
    assert truth.in_frame and 0.2 < truth.in_frame_fraction < 0.8
    assert truth.visibility == pytest.approx(truth.in_frame_fraction, abs=0.05)
    x, _, w, _ = truth.visible_box
    assert x + w == INTR.width  # the visible part touches the border


def test_target_masks_select_each_group_of_bodies():
    body_ids = np.array([[-1, 3, 3, 4], [5, 5, 4, -1]])
    single, pair, absent = target_masks(body_ids, [(3,), (4, 5), (9,)])
    np.testing.assert_array_equal(single, body_ids == 3)
    np.testing.assert_array_equal(pair, (body_ids == 4) | (body_ids == 5))
    assert not absent.any() and absent.shape == body_ids.shape


def intrinsics_row(intr: Intrinsics) -> np.ndarray:
    return np.array([intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height])


def test_frame_truths_of_hand_computed_boxes():
    # camera at the origin looking along +y (optical x = east, y = down, z = north)
    pose = look_at((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    intr = Intrinsics(160, 120, math.radians(70.0))
    level = (0.0, 0.0, 0.0, 1.0)
    # a 2 m cube 20 m ahead: its near face (19 m) spans fx * 1 / 19 px about the centre;
    # a thin 2 m square standing on the image's right border, half inside; a cube behind
    # the camera; a long box through the camera's near plane
    edge_x = (intr.width - intr.cx) * 20.0 / intr.fx
    centres = np.array([(0.0, 20.0, 0.0), (edge_x, 20.0, 0.0), (0.0, -10.0, 0.0),
                        (0.0, 0.0, 0.0)])
    halves = np.array([(1.0, 1.0, 1.0), (1.0, 1e-6, 1.0), (1.0, 1.0, 1.0), (0.5, 5.0, 0.5)])
    out = np.empty((4, 8))
    frame_truths(pose.rotation, pose.position, intrinsics_row(intr), centres,
                 np.array([level] * 4), halves, 4, out)
    reach = intr.fx * 1.0 / 19.0
    np.testing.assert_allclose(out[0, :4], [intr.cx - reach, intr.cy - reach, intr.cx + reach,
                                            intr.cy + reach], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(out[0, 4:], [20.0, intr.cx, intr.cy, 1.0], rtol=0.0, atol=1e-9)
    assert out[1, 7] == pytest.approx(0.5, abs=1e-6)
    assert out[1, 5] == pytest.approx(intr.width, abs=1e-9)
    assert np.isnan(out[2, :4]).all() and np.isnan(out[2, 5:7]).all() and out[2, 7] == 0.0
    assert out[2, 4] == pytest.approx(10.0)
    assert np.isfinite(out[3, :4]).all()  # clipped at the near plane: still bounded
    # only the first fraction_rows rows get a fraction
    frame_truths(pose.rotation, pose.position, intrinsics_row(intr), centres,
                 np.array([level] * 4), halves, 1, out)
    assert out[0, 7] == 1.0 and np.isnan(out[1:, 7]).all()


def test_frame_truths_are_ground_truth_without_a_render():
    # random poses and boxes: ahead, at the border, across the near plane, behind;
    # every row against the plain functions (clipped_projection, the hull and its clip)
    intr = Intrinsics(160, 120, math.radians(70.0))
    rng = np.random.default_rng(3)
    kinds = set()
    for _ in range(300):
        eye = rng.uniform(-20.0, 20.0, 3)
        pose = look_at(eye, eye + rng.standard_normal(3))
        ahead = pose.rotation[:, 2]
        centres = eye + ahead * rng.uniform(-5.0, 40.0, (4, 1)) + rng.uniform(-15, 15, (4, 3))
        quaternions = rng.standard_normal((4, 4))
        quaternions /= np.linalg.norm(quaternions, axis=1)[:, None]
        halves = rng.uniform(0.1, 3.0, (4, 3))
        out = np.empty((4, 8))
        frame_truths(pose.rotation, pose.position, intrinsics_row(intr), centres, quaternions,
                     halves, 4, out)
        for i in range(4):
            box = OrientedBox(centres[i], rotation_from_quaternion(quaternions[i]), halves[i])
            expected = ground_truth(None, box, pose, intr, None)
            truth = geometry_truth(out[i], intr.width, intr.height)
            for name in ("projected_box", "centre_px"):
                np.testing.assert_allclose(getattr(truth, name), getattr(expected, name),
                                           rtol=1e-12, atol=1e-9)
            for name in ("visibility", "in_frame_fraction", "distance_m"):
                assert getattr(truth, name) == pytest.approx(getattr(expected, name),
                                                             rel=1e-12, abs=1e-12)
            assert truth.in_frame == expected.in_frame and truth.visible_pixels == 0
            points = clipped_projection(box, pose, intr)
            kinds.add("behind" if len(points) == 0 else "out" if not expected.in_frame else
                      "inside" if expected.in_frame_fraction == 1.0 else "partly in")
    assert kinds == {"behind", "out", "inside", "partly in"}


@pytest.mark.parametrize("stabilised", [True, False])
def test_compiled_camera_pose_is_the_gimbals(stabilised):
    gimbal = Gimbal(GimbalConfig(stabilised=stabilised, mount_offset_m=(0.05, 0.02, -0.08)))
    rng = np.random.default_rng(8)
    rotation, position = np.empty((3, 3)), np.empty(3)
    for _ in range(200):
        quaternion = rng.standard_normal(4)
        quaternion /= np.linalg.norm(quaternion)
        drone = rng.uniform(-50.0, 50.0, 3)
        pitch, yaw = rng.uniform(-1.6, 0.5), rng.uniform(-math.pi, math.pi)
        expected = gimbal.pose_at(drone, quaternion, pitch, yaw)
        camera_pose_of(drone, quaternion, pitch, yaw,
                       np.asarray(gimbal.config.mount_offset_m), stabilised, rotation, position)
        np.testing.assert_allclose(rotation, expected.rotation, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(position, expected.position, rtol=0.0, atol=1e-12)
