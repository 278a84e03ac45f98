"""Camera-motion compensation: the rotation homography, the loop's H, adtrack_plus's prior."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest
from test_envs_loop import straight_car_config

import adtrack
from adtrack.camera_motion import check_homography, map_points, rotation_homography
from adtrack.errors import InvalidValue
from adtrack.presets import PRESETS
from envs.loop import PursuitLoop
from sim.camera import project
from sim.control import VelocitySetpoint

W, H = 160, 120
HFOV = math.radians(70.0)
F = 0.5 * W / math.tan(0.5 * HFOV)  # 114.25 px
K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])


def yawed(angle_rad: float) -> np.ndarray:
    """Camera-to-world rotation of a camera panned right by ``angle_rad`` from the identity.

    The optical frame is x right, y down, z forward; panning right turns z towards +x
    about the down axis y.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def tilted_up(angle_rad: float) -> np.ndarray:
    """Camera-to-world rotation of a camera tilted up by ``angle_rad`` (z turns towards -y)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_pure_yaw_moves_the_principal_point_by_f_tan_angle():
    angle = math.radians(5.0)
    h = rotation_homography(K, np.eye(3), yawed(angle))
    # The scene point on the old optical axis is now angle to the left of the new one.
    (u, v), = map_points(h, [(W / 2, H / 2)])
    assert u == pytest.approx(W / 2 - F * math.tan(angle), abs=1e-9)  # 80 - 9.996 px
    assert v == pytest.approx(H / 2, abs=1e-9)
    assert h[2, 2] == 1.0


def test_pure_tilt_moves_the_principal_point_down_by_f_tan_angle():
    angle = math.radians(3.0)
    (u, v), = map_points(rotation_homography(K, np.eye(3), tilted_up(angle)), [(W / 2, H / 2)])
    assert (u, v) == pytest.approx((W / 2, H / 2 + F * math.tan(angle)), abs=1e-9)


def test_homography_maps_the_rays_of_a_rotated_camera():
    """Any pixel: H sends it where the same world direction projects after the rotation."""
    previous, current = yawed(0.2) @ tilted_up(-0.4), tilted_up(0.1) @ yawed(-0.05)
    h = rotation_homography(K, previous, current)
    pixels = np.array([[3.5, 7.25], [150.0, 110.0], [80.0, 60.0]])
    rays = np.column_stack([(pixels - K[:2, 2]) / F, np.ones(3)]) @ previous.T  # world
    cam = rays @ current  # world -> current optical frame
    expected = F * cam[:, :2] / cam[:, 2:] + K[:2, 2]
    np.testing.assert_allclose(map_points(h, pixels), expected, atol=1e-9)


@pytest.mark.parametrize(("value", "message"), [
    (np.eye(2), "3x3 matrix, got shape"),
    ([[1, 0, 0], [0, 1, 0], [0, 0, math.nan]], "must be finite"),
    ([[1, 0, 0], [0, 1, 0], [0, 0, 0]], r"\[2, 2\] is 0"),
    ([[1, 2, 3], [2, 4, 6], [0, 0, 1]], "not invertible"),
    ("eye", "3x3 array of numbers"),
])
def test_bad_homographies_are_refused_by_name(value, message):
    with pytest.raises(InvalidValue, match=message):
        check_homography(value, "H")
    tracker = adtrack.create("adtrack_plus")
    with pytest.raises(InvalidValue, match=message):
        tracker.camera_motion(value)


def test_check_homography_scales_to_unit_corner():
    np.testing.assert_allclose(check_homography(2.0 * np.eye(3)), np.eye(3))


# -- adtrack_plus on a synthetic scene seen by a panning camera

CANVAS_OFFSET = np.array([200.0, 100.0])  # canvas (u, v) of frame 0's top-left corner
TARGET_UV = np.array([330.0, 160.0])  # target centre on the canvas (frame 0: 130, 60)
TARGET_SIDE = 12


def _shift(du: float, dv: float) -> np.ndarray:
    return np.array([[1.0, 0.0, du], [0.0, 1.0, dv], [0.0, 0.0, 1.0]])


def canvas() -> np.ndarray:
    """A dim textured scene with one bright patterned target (uint8 RGB)."""
    rng = np.random.default_rng(3)
    texture = cv2.GaussianBlur(rng.uniform(0, 60, (400, 600)).astype(np.float32), (0, 0), 4)
    image = np.clip(20 + texture, 0, 255)
    x0, y0 = (TARGET_UV - TARGET_SIDE / 2).astype(int)
    patch = np.full((TARGET_SIDE, TARGET_SIDE), 200.0)
    patch[3:9, 3:9] = 90.0
    patch[5:7, :] = 250.0
    image[y0:y0 + TARGET_SIDE, x0:x0 + TARGET_SIDE] = patch
    return np.repeat(image.astype(np.uint8)[..., None], 3, axis=2)


def view(scene: np.ndarray, canvas_to_frame: np.ndarray) -> np.ndarray:
    """The frame whose continuous pixel p shows the canvas at ``canvas_to_frame^-1 p``.

    OpenCV puts pixel centres at integers; ours are at i + 0.5.
    """
    to_cv = _shift(-0.5, -0.5) @ canvas_to_frame @ _shift(0.5, 0.5)
    return cv2.warpPerspective(scene, to_cv, (W, H), flags=cv2.INTER_LINEAR)


def pan_sequence(steps: dict[int, float], frames: int):
    """Frames of a camera that pans right by ``steps[t]`` radians just before frame t.

    Returns the frames, the homography of each frame from the previous one, and the
    target's true centre (u, v) in each.
    """
    scene = canvas()
    attitude = np.eye(3)
    mapping = _shift(*-CANVAS_OFFSET)  # canvas -> frame 0
    images, homographies, centres = [], [], []
    for t in range(frames):
        turned = attitude @ yawed(steps.get(t, 0.0))
        step = rotation_homography(K, attitude, turned)
        attitude, mapping = turned, step @ mapping
        images.append(view(scene, mapping))
        homographies.append(step)
        centres.append(map_points(mapping, TARGET_UV))
    return images, homographies, centres


def track_errors(name: str, camera_motion: bool) -> list[float]:
    plus = replace(PRESETS["adtrack_plus"].plus, camera_motion=camera_motion)
    tracker = adtrack.create(name, plus=plus)
    # The camera pans 18 degrees at frame 8 (the target jumps about 37 px left, more than
    # half the 60 px search window) and 1 degree a frame from frame 14 on.
    steps = {8: math.radians(18.0), **{t: math.radians(1.0) for t in range(14, 24)}}
    images, homographies, centres = pan_sequence(steps, 24)
    u, v = centres[0]
    tracker.init(images[0], (u - TARGET_SIDE / 2, v - TARGET_SIDE / 2, TARGET_SIDE,
                             TARGET_SIDE))
    errors = []
    for image, homography, centre in zip(images[1:], homographies[1:], centres[1:],
                                         strict=True):
        tracker.camera_motion(homography)
        x, y, w, h = tracker.update(image).box
        errors.append(float(np.hypot(x + w / 2 - centre[0], y + h / 2 - centre[1])))
    return errors


def test_plus_with_the_prior_follows_a_target_through_a_camera_jump():
    with_prior = track_errors("adtrack_plus", camera_motion=True)
    without = track_errors("adtrack_plus", camera_motion=False)
    assert max(with_prior) < 3.0  # px, every frame, through the jump and the slow pan
    assert min(without[7:]) > 20.0  # left behind at the jump (frame 8), never found again


def test_the_faithful_preset_has_no_camera_motion_method():
    assert not hasattr(adtrack.create("adtrack"), "camera_motion")


# -- the closed loop's homography


def test_loop_homography_maps_a_fixed_world_point_between_frames():
    """Hovering while the gimbal pans and tilts: H carries a far point's projection along."""
    point = np.array([37.0, 250.0, 5.0])  # world, metres: some 250 m ahead of the drone
    errors, moves = [], []
    with PursuitLoop(straight_car_config(), tracker=None, controller=None) as loop:
        first = loop.reset(seed=0)
        assert first.camera_homography is None
        pose = loop.session.camera.pose_in(loop.world)
        for _ in range(12):
            step = loop.step(VelocitySetpoint(), gimbal_rates=(0.3, -0.8))
            now = loop.session.camera.pose_in(loop.world)
            before = project(point, pose, loop.intrinsics)[:2]
            after = project(point, now, loop.intrinsics)[:2]
            errors.append(float(np.hypot(*(map_points(step.camera_homography, before) -
                                            after))))
            moves.append(float(np.hypot(*(after - before))))
            pose = now
    assert min(moves) > 2.0  # px a frame: the rotation is seen (0.8 rad/s at 25 Hz)
    assert max(errors) < 0.05  # px


class Recorder:
    """Wraps a tracker; records the homographies given and what it was asked in order."""

    def __init__(self, inner, fail: bool = False) -> None:
        self.inner, self.fail = inner, fail
        self.calls: list[tuple[str, object]] = []
        self.confidence_level = 1.0

    def camera_motion(self, homography):
        self.calls.append(("camera_motion", homography))
        if self.fail:
            raise RuntimeError("no IMU")

    def update(self, frame):
        self.calls.append(("update", None))
        return self.inner.update(frame)


def test_loop_gives_the_homography_before_update_and_a_failure_is_a_lost_frame():
    with PursuitLoop(straight_car_config(), tracker="adtrack", controller="ibvs") as loop:
        loop.reset(seed=0)
        loop.tracker = recorder = Recorder(loop.tracker)
        steps = [loop.step() for _ in range(3)]
        assert [name for name, _ in recorder.calls] == ["camera_motion", "update"] * 3
        for (_, given), step in zip(recorder.calls[::2], steps, strict=True):
            assert given is step.camera_homography
        loop.tracker = Recorder(recorder.inner, fail=True)
        failed = loop.step()
    assert failed.track is None and failed.tracker_error == "camera_motion raised " \
        "RuntimeError: no IMU"
    assert loop.tracker_errors == 1


def test_gyro_noise_is_seeded_and_of_the_configured_size():
    sigma = 0.004  # rad per axis and frame

    def homographies(noise: float) -> list[np.ndarray]:
        config = replace(straight_car_config(), gyro_noise_rad=noise)
        with PursuitLoop(config, tracker=None, controller=None) as loop:
            loop.reset(seed=1)
            return [loop.step(VelocitySetpoint(), gimbal_rates=(0.0, 0.5)).camera_homography
                    for _ in range(40)]

    exact, noisy, again = homographies(0.0), homographies(sigma), homographies(sigma)
    assert all(np.array_equal(a, b) for a, b in zip(noisy, again, strict=True))
    centre = np.array([W / 2, H / 2])
    # A small rotation error (ex, ey, ez) moves the principal point by f (ey, -ex): its
    # squared displacement averages 2 f^2 sigma^2 (chi-square with 80 degrees of freedom
    # over the 40 frames: within +-45 % with probability > 0.99).
    squares = [float(np.sum((map_points(n, centre) - map_points(e, centre)) ** 2))
               for n, e in zip(noisy, exact, strict=True)]
    assert np.mean(squares) / (2 * F**2 * sigma**2) == pytest.approx(1.0, rel=0.45)


def test_gyro_noise_must_be_a_non_negative_angle():
    with pytest.raises(InvalidValue, match="gyro_noise_rad"):
        replace(straight_car_config(), gyro_noise_rad=-0.01)
