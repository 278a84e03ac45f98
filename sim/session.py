"""Camera sessions over a :class:`sim.world.World`: physics, render, light, sensor, truth.

Each :meth:`Session.step` advances the world's physics to the next camera frame
time (frame ``k`` is at ``k / camera_hz`` seconds after the reset; the physics
rate need not be a multiple of the camera rate), stepping the gimbal with every
physics step, then renders the unlit scene from the gimbal camera, lights it with
the world's lights and ambient, runs the sensor, and computes the ground truth of
every target. The caller commands the drone (``world.drone.set_velocity_setpoint``)
and the gimbal (``session.camera.gimbal.set_angles`` / ``set_rates``) between steps.

Light: the world's ambient light and sun (``World.ambient``, ``World.sun``) replace
those of the night camera's :class:`sim.nightcam.Environment`; the sky luminance
comes from the camera environment.

Motion blur uses the camera's motion over the exposure (its pose at the physics
step nearest to ``t - exposure_s`` and now) and every target's velocity.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, spec, spec_factory
from sim import glrender
from sim.camera import CameraConfig, CameraPose, GimbalCamera
from sim.groundtruth import GroundTruth, OrientedBox, ground_truth, target_masks
from sim.nightcam import Environment, ExposureMotion, NightCamera, NightCameraConfig
from sim.quadrotor import rotation_from_quaternion

if TYPE_CHECKING:
    from sim.world import World


@dataclass(frozen=True)
class SessionConfig:
    """Camera side of a session (the frame rate is at most the world's physics rate)."""

    camera: CameraConfig = spec_factory(CameraConfig, "Resolution, field of view, gimbal, "
                                                      "renderer policy.")
    night: NightCameraConfig = spec_factory(NightCameraConfig, "Sensor, sky, lighting "
                                                               "numerics and ISP.")
    camera_hz: float = spec(30.0, "Frame rate.", unit="Hz", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

    @classmethod
    def preset(cls, name: str, **camera: object) -> SessionConfig:
        """Night camera preset ``name`` with a :class:`CameraConfig` built from ``camera``."""
        return cls(camera=CameraConfig(**camera),  # type: ignore[arg-type]
                   night=NightCameraConfig.preset(name))


@dataclass(frozen=True)
class CameraFrame:
    """One camera frame.

    Attributes
    ----------
    image : (H, W, 3) uint8
        Tone-mapped RGB frame.
    time_s : float
        Simulation time of the frame, seconds since the reset.
    index : int
        Frame number since the reset (0 for the frame returned by :meth:`Session.reset`).
    metadata : dict
        JSON-ready per-frame values: exposure, gain, camera pose and gimbal angles,
        drone and target states (with the mean illuminance on each target's visible
        pixels, lux), renderer, ground truth of every target.
    truth : GroundTruth
        Ground truth of THE target (``world.targets[0]``).
    others : tuple of GroundTruth
        Ground truth of the distractors, in ``world.targets[1:]`` order.
    """

    image: np.ndarray
    time_s: float
    index: int
    metadata: dict[str, object]
    truth: GroundTruth
    others: tuple[GroundTruth, ...] = ()


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Axis * angle (3,) of a rotation matrix (log map)."""
    cos = min(1.0, max(-1.0, 0.5 * (np.trace(rotation) - 1.0)))
    angle = math.acos(cos)
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                     rotation[1, 0] - rotation[0, 1]])
    if angle < 1e-9:
        return 0.5 * skew
    return skew * (angle / (2.0 * math.sin(angle)))


def _mean_in_box(planes: np.ndarray, mask: np.ndarray,
                 box: tuple[float, float, float, float]) -> float | None:
    """Mean of ``planes`` (C, H, W) over the pixels of ``mask`` (H, W), None when empty.

    ``box`` is the mask's tight ``(x, y, w, h)`` box (:func:`sim.groundtruth.mask_box`,
    NaN when empty): only that window is read, the pixels are the same.
    """
    x, y, w, h = box
    if not math.isfinite(x):
        return None
    rows, cols = slice(int(y), int(y + h)), slice(int(x), int(x + w))
    return float(planes[:, rows, cols][:, mask[rows, cols]].mean())


def _pose_dict(pose: CameraPose) -> dict[str, list[float]]:
    return {"position_m": pose.position.tolist(), "rotation": pose.rotation.tolist()}


class Session:
    """Frames from the gimbal camera of ``world``'s drone.

    Parameters
    ----------
    world : sim.world.World
        The world (owned by the caller; the session never rebuilds it).
    config : SessionConfig
    seed : int
        Seeds the sensor (fixed pattern and temporal noise); :meth:`reset` re-seeds
        the temporal noise and the world.

    Attributes
    ----------
    camera : GimbalCamera
    night : NightCamera
    last_timing_ms : dict of str to float
        Thread CPU time of the stages of the last frame (physics, render, night
        model, truth), milliseconds; for benchmarks, not part of the metadata.
    """

    def __init__(self, world: World, config: SessionConfig = SessionConfig(),
                 seed: int = 0) -> None:
        if config.camera_hz > world.physics_hz:
            raise InvalidValue(f"SessionConfig.camera_hz ({config.camera_hz}) exceeds the physics "
                             f"rate ({world.physics_hz} Hz)")
        self.world = world
        self.config = config
        self.camera = GimbalCamera(config.camera)
        self.camera.renderer_for(world)  # fail early on an impossible renderer request
        self.night = NightCamera(config.night, self.camera.intrinsics, seed,
                                 frame_period_s=1.0 / config.camera_hz)
        self.seed = int(seed)
        self.last_timing_ms: dict[str, float] = {}
        self.index = 0
        # (time_s, drone position, drone quaternion, gimbal pitch, gimbal yaw) at every
        # physics step of the current frame; camera poses are made only where used.
        self._history: list[tuple[float, tuple, tuple, float, float]] = []

    @property
    def environment(self) -> Environment:
        """The sky of the camera preset with the world's ambient light and sun."""
        env = self.config.night.environment
        sun = self.world.sun
        return replace(env, ambient=self.world.ambient,
                       celestial=() if sun is None else (sun,))

    def describe(self) -> dict[str, object]:
        """Static parameters of the camera side (camera, gimbal, sensor, sky, rates), JSON-ready."""
        cam = self.config.camera
        renderer = self.camera.renderer_for(self.world)
        return {
            "camera": {"width": cam.width, "height": cam.height, "hfov_rad": cam.hfov_rad,
                       "near_m": cam.near_m, "far_m": cam.far_m,
                       "renderer": renderer,
                       "gl_device": glrender.device() if renderer == "gl" else None,
                       "gimbal": asdict(cam.gimbal)},
            "camera_hz": self.config.camera_hz,
            "physics_hz": self.world.physics_hz,
            **self.night.describe(),
            "environment": self.environment.to_dict(),
        }

    def reset(self, seed: int | None = None) -> CameraFrame:
        """Reset the world (``World.reset(seed)``), the gimbal and the sensor; return frame 0."""
        self.world.reset(seed)
        self.camera.gimbal.reset()
        self.night.reset(self.seed if seed is None else int(seed))
        self.index = 0
        self._history = [self._snapshot()]
        return self._capture({"physics": 0.0})

    def step(self) -> CameraFrame:
        """Advance to the next camera frame and return it."""
        world = self.world
        t0 = time.thread_time()
        self.index += 1
        frame_time = self.index / self.config.camera_hz
        dt = 1.0 / world.physics_hz
        self._history = self._history[-1:]
        while world.time_s < frame_time - 1e-9:
            world.step()
            self.camera.gimbal.step(dt)
            self._history.append(self._snapshot())
        return self._capture({"physics": 1e3 * (time.thread_time() - t0)})

    def _snapshot(self) -> tuple[float, tuple, tuple, float, float]:
        """What the camera pose now is made of.

        Time (s), drone position (m) and quaternion ``(x, y, z, w)``, gimbal pitch and yaw (rad).
        """
        position, quaternion = self.world.drone.pose()
        gimbal = self.camera.gimbal
        return (self.world.time_s, position, quaternion, gimbal.pitch_rad, gimbal.yaw_rad)

    def _motion(self, pose: CameraPose, exposure_s: float,
                masks: list[tuple[np.ndarray, np.ndarray]]) -> ExposureMotion:
        now = self._history[-1][0]
        start_time, position, quaternion, pitch_rad, yaw_rad = min(
            self._history, key=lambda item: abs(item[0] - (now - exposure_s)))
        span = now - start_time
        if span <= 0.0:
            velocity = np.zeros(3)
            angular = np.zeros(3)
        else:
            start = self.camera.gimbal.pose_at(np.asarray(position), np.asarray(quaternion),
                                               pitch_rad, yaw_rad)
            velocity = (pose.position - start.position) / span
            angular = _rotation_vector(pose.rotation @ start.rotation.T) / span
        return ExposureMotion(velocity, angular, tuple(masks))

    def _capture(self, timing: dict[str, float]) -> CameraFrame:
        world = self.world
        t0 = time.thread_time()
        view = self.camera.view(world)
        buffers = view.buffers
        t1 = time.thread_time()
        body_ids = buffers.body_ids
        targets = world.targets
        masks = target_masks(body_ids, [world.body_ids_of_target(i)
                                        for i in range(len(targets))])
        moving = [(mask, np.asarray(t.velocity)) for mask, t in zip(masks, targets, strict=True)
                  if mask.any()]
        motion = self._motion(view.pose, self.night.sensor.exposure.exposure_s, moving)
        # Lamp flicker is averaged over the exposure that ends now.
        lights = world.lights(exposure_s=self.night.sensor.exposure.exposure_s)
        shot = self.night.capture(buffers.albedo, buffers.geometry, buffers.depth_m, view.pose,
                                  lights, self.environment, motion, buffers.emission)
        t2 = time.thread_time()
        truths = []
        for mask, target in zip(masks, targets, strict=True):
            box = OrientedBox(target.position, rotation_from_quaternion(target.quaternion),
                              target.half_extents)
            truths.append(ground_truth(mask, box, view.pose, self.camera.intrinsics,
                                       buffers.depth_m))
        t3 = time.thread_time()
        self.last_timing_ms = {**timing, "render": 1e3 * (t1 - t0), "night": 1e3 * (t2 - t1),
                               "truth": 1e3 * (t3 - t2)}
        drone = world.drone.state()
        metadata: dict[str, object] = {
            "frame": self.index,
            "time_s": world.time_s,
            **shot.metadata,
            "renderer": buffers.renderer,
            "camera_pose": _pose_dict(view.pose),
            "gimbal": self.camera.gimbal.state(),
            "camera_velocity_mps": motion.camera_velocity.tolist(),
            "camera_angular_velocity_rad_s": motion.camera_angular_velocity.tolist(),
            "drone": {"position_m": drone.position.tolist(),
                      "velocity_mps": drone.velocity.tolist(),
                      "euler_ned_rad": drone.euler.tolist()},
            "targets": [
                {"name": t.name, "kind": t.kind, "position_m": np.asarray(t.position).tolist(),
                 "velocity_mps": np.asarray(t.velocity).tolist(), "yaw_rad": float(t.yaw),
                 "illuminance_lux": _mean_in_box(shot.lux, mask, truth.visible_box),
                 "truth": truth.to_dict()}
                for t, truth, mask in zip(targets, truths, masks, strict=True)
            ],
        }
        return CameraFrame(image=shot.image, time_s=world.time_s,
                           index=self.index, metadata=metadata, truth=truths[0],
                           others=tuple(truths[1:]))
