"""Pinhole intrinsics, camera poses and the stabilised 2-axis gimbal under the drone.

Conventions
-----------
* World frame: PyBullet axes, x east, y north, z up, metres.
* Camera optical frame (OpenCV): x right, y down, z forward along the optical axis.
  A :class:`CameraPose` holds ``rotation`` (3, 3), whose columns are the optical
  axes expressed in the world frame (camera -> world), and ``position`` (3,), the
  centre of projection in the world frame.
* Image coordinates are continuous and 0-based: pixel ``(col i, row j)`` covers
  ``[i, i+1) x [j, j+1)``; its centre is ``(i + 0.5, j + 0.5)``; row 0 is the top.
  Boxes are ``(x, y, w, h)`` in these coordinates.
* Gimbal angles follow the body FRD / NED habit of the flight controller
  (and of DJI gimbals): ``pitch_rad`` is the elevation of the optical axis above
  the horizon (``-pi/2`` looks straight down), ``yaw_rad`` is the pan relative to
  the drone heading, positive to the right (clockwise seen from above).
* The drone body frame is PyBullet's base frame of the quadrotor: x forward,
  y left, z up (FLU).
"""

from __future__ import annotations

import math
import typing
import weakref
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from adtrack.errors import InvalidValue
from adtrack.fields import (
    check_argument,
    check_fields,
    invalid,
    required,
    spec,
    spec_factory,
)
from sim import glrender
from sim.quadrotor import rotation_from_quaternion
from sim.render import (
    RenderBuffers,
    RendererPolicy,
    choose_renderer,
    render_view,
    wants_egl,
)

#: The renderer policies of :data:`sim.render.RendererPolicy`.
RENDERER_POLICIES: tuple[str, ...] = typing.get_args(RendererPolicy)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics with square pixels and the principal point at the image centre.

    Attributes
    ----------
    fx, fy : float
        Focal lengths in pixels (``fx = fy = (width / 2) / tan(hfov / 2)``).
    cx, cy : float
        Principal point in continuous image coordinates (``width / 2, height / 2``).
    """

    width: int = required("Image width.", unit="px", low=2)
    height: int = required("Image height.", unit="px", low=2)
    hfov_rad: float = required("Horizontal field of view.", unit="rad", low=0.0, high=math.pi,
                               low_open=True, high_open=True)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def fx(self) -> float:
        """Horizontal focal length, pixels."""
        return 0.5 * self.width / math.tan(0.5 * self.hfov_rad)

    @property
    def fy(self) -> float:
        """Vertical focal length, pixels (square pixels)."""
        return self.fx

    @property
    def cx(self) -> float:
        """Principal point column, continuous image coordinates."""
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        """Principal point row, continuous image coordinates."""
        return 0.5 * self.height

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view, radians."""
        return 2.0 * math.atan(0.5 * self.height / self.fy)

    def matrix(self) -> np.ndarray:
        """Return the (3, 3) float64 camera matrix ``K``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @cached_property
    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(gx, gy)``, (H, W) float32 each: ``X/Z`` and ``Y/Z`` of the pixel-centre rays."""
        gx = (np.arange(self.width, dtype=np.float64) + 0.5 - self.cx) / self.fx
        gy = (np.arange(self.height, dtype=np.float64) + 0.5 - self.cy) / self.fy
        grid_x, grid_y = np.meshgrid(gx.astype(np.float32), gy.astype(np.float32))
        return grid_x, grid_y


_EYE = np.eye(3)
#: ``np.allclose(R^T R, I, atol=1e-6)``'s elementwise bound (``atol + rtol |I|``, rtol 1e-5),
#: precomputed: the pose check runs every frame and allclose costs more than the product.
_ORTHONORMAL_TOLERANCE = 1e-6 + 1e-5 * np.abs(_EYE)


@dataclass(frozen=True)
class CameraPose:
    """Camera pose in the world frame.

    Parameters
    ----------
    rotation : (3, 3) float
        Camera-to-world rotation; columns are the optical x (right), y (down) and
        z (forward) axes in world coordinates.
    position : (3,) float
        Centre of projection in the world frame, metres.
    """

    rotation: np.ndarray
    position: np.ndarray

    def __post_init__(self) -> None:
        rotation = np.asarray(self.rotation, dtype=np.float64)
        position = np.asarray(self.position, dtype=np.float64)
        if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)):
            raise InvalidValue(f"CameraPose.rotation must be a finite (3, 3) array, "
                               f"got {rotation!r}")
        if not np.all(np.abs(rotation.T @ rotation - _EYE) <= _ORTHONORMAL_TOLERANCE):
            raise InvalidValue("CameraPose.rotation must be orthonormal")
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise InvalidValue(f"CameraPose.position must be 3 finite numbers, got {position!r}")
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "position", position)

    @property
    def forward(self) -> np.ndarray:
        """Optical axis (unit, world frame)."""
        return self.rotation[:, 2]

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """Transform (..., 3) world points (m) into the optical frame (m)."""
        return (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation

    def camera_to_world(self, points: np.ndarray) -> np.ndarray:
        """Transform (..., 3) optical-frame points (m) into the world frame (m)."""
        return np.asarray(points, dtype=np.float64) @ self.rotation.T + self.position


def project(points_world: np.ndarray, pose: CameraPose, intrinsics: Intrinsics) -> np.ndarray:
    """Project world points through the pinhole model.

    Parameters
    ----------
    points_world : (..., 3) float
        Points in the world frame, metres.
    pose : CameraPose
    intrinsics : Intrinsics

    Returns
    -------
    (..., 3) float64
        ``(u, v, z)``: continuous image coordinates (pixels) and depth along the
        optical axis (metres). ``u, v`` are NaN where ``z <= 0`` (behind the camera).
    """
    cam = pose.world_to_camera(points_world)
    z = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(z > 0.0, z, np.nan)
        u = intrinsics.fx * cam[..., 0] / safe + intrinsics.cx
        v = intrinsics.fy * cam[..., 1] / safe + intrinsics.cy
    return np.stack([u, v, z], axis=-1)


def look_rotation(heading_rad: float, pitch_rad: float) -> np.ndarray:
    """Camera-to-parent rotation of a roll-free camera.

    Parameters
    ----------
    heading_rad : float
        Azimuth of the optical axis in the parent frame, counter-clockwise from +x
        about +z (ENU / PyBullet sense).
    pitch_rad : float
        Elevation of the optical axis above the parent's x-y plane.

    Returns
    -------
    (3, 3) float64
        Columns: right, down, forward. The right axis stays horizontal, so the
        image never rolls and looking straight down is well defined.
    """
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    ch, sh = math.cos(heading_rad), math.sin(heading_rad)
    fx, fy, fz = cp * ch, cp * sh, sp
    rx, ry, rz = sh, -ch, 0.0
    dx, dy, dz = fy * rz - fz * ry, fz * rx - fx * rz, fx * ry - fy * rx  # forward x right
    return np.array([[rx, dx, fx], [ry, dy, fy], [rz, dz, fz]])


def heading_of(rotation_body_to_world: np.ndarray) -> float:
    """Heading (rad, CCW from +x) of a body's x axis projected on the horizontal plane."""
    forward = rotation_body_to_world[:, 0]
    return math.atan2(forward[1], forward[0])


def _wrap(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to ``[low, high]`` (``np.clip`` of one float, without numpy)."""
    return float(min(max(value, low), high))


@dataclass(frozen=True)
class GimbalConfig:
    """A 2-axis (pitch, yaw) gimbal; each pair of limits is ``(low, high)`` with ``low < high``.

    ``stabilised`` True is an ideal 3-axis-like stabilisation of a 2-axis pan/tilt (the
    image horizon stays level); False makes the gimbal rigid to the body, so the image
    rolls and pitches with it.
    """

    pitch_limits_rad: tuple[float, float] = spec((-math.pi / 2.0, math.pi / 6.0),
                                                 "Allowed pitch range (-90 deg .. +30 deg).",
                                                 unit="rad")
    yaw_limits_rad: tuple[float, float] = spec((-math.pi, math.pi), "Allowed pan range "
                                               "relative to the drone heading, positive right.",
                                               unit="rad")
    max_pitch_rate_rad_s: float = spec(math.radians(120.0), "Slew-rate limit of the pitch axis.",
                                       unit="rad/s", low=0.0, low_open=True)
    max_yaw_rate_rad_s: float = spec(math.radians(120.0), "Slew-rate limit of the pan axis.",
                                     unit="rad/s", low=0.0, low_open=True)
    initial_pitch_rad: float = spec(math.radians(-45.0), "Pitch after Gimbal.reset, clipped to "
                                                         "the limits.", unit="rad")
    initial_yaw_rad: float = spec(0.0, "Pan after Gimbal.reset, clipped to the limits.",
                                  unit="rad")
    stabilised: bool = spec(True, "Camera ignores the drone's roll and pitch.")
    mount_offset_m: tuple[float, float, float] = spec((0.05, 0.0, -0.08), "Centre of projection "
                                                      "in the drone body frame (FLU).", unit="m")

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("pitch_limits_rad", "yaw_limits_rad"):
            low, high = getattr(self, name)
            if not low < high:
                invalid(self, name, "(low, high) with low < high")


class Gimbal:
    """Rate-limited pan/tilt state, commanded by angles or by rates.

    Parameters
    ----------
    config : GimbalConfig
    """

    def __init__(self, config: GimbalConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Return to the initial angles with the command equal to the state."""
        cfg = self.config
        self.pitch_rad = float(np.clip(cfg.initial_pitch_rad, *cfg.pitch_limits_rad))
        self.yaw_rad = float(np.clip(cfg.initial_yaw_rad, *cfg.yaw_limits_rad))
        self._target = (self.pitch_rad, self.yaw_rad)
        self._rates: tuple[float, float] | None = None

    def set_angles(self, pitch_rad: float, yaw_rad: float) -> None:
        """Command target angles (rad); the gimbal slews there at its rate limits."""
        if not (math.isfinite(pitch_rad) and math.isfinite(yaw_rad)):
            raise InvalidValue(f"gimbal angles must be finite, got {(pitch_rad, yaw_rad)!r}")
        cfg = self.config
        self._target = (
            float(np.clip(pitch_rad, *cfg.pitch_limits_rad)),
            float(np.clip(yaw_rad, *cfg.yaw_limits_rad)),
        )
        self._rates = None

    def set_rates(self, pitch_rate_rad_s: float, yaw_rate_rad_s: float) -> None:
        """Command angular rates (rad/s), clipped to the limits, held until the next command."""
        if not (math.isfinite(pitch_rate_rad_s) and math.isfinite(yaw_rate_rad_s)):
            raise InvalidValue(
                f"gimbal rates must be finite, got {(pitch_rate_rad_s, yaw_rate_rad_s)!r}"
            )
        cfg = self.config
        self._rates = (
            _clamp(pitch_rate_rad_s, -cfg.max_pitch_rate_rad_s, cfg.max_pitch_rate_rad_s),
            _clamp(yaw_rate_rad_s, -cfg.max_yaw_rate_rad_s, cfg.max_yaw_rate_rad_s),
        )

    def step(self, dt_s: float) -> None:
        """Advance the gimbal by ``dt_s`` seconds (> 0)."""
        self.steps(dt_s, 1)

    def steps(self, dt_s: float, count: int) -> None:
        """Advance the gimbal by ``count`` steps of ``dt_s`` seconds (> 0) each."""
        if not dt_s > 0.0:
            raise InvalidValue(f"dt_s must be > 0, got {dt_s!r}")
        cfg = self.config
        (pitch_low, pitch_high), (yaw_low, yaw_high) = cfg.pitch_limits_rad, cfg.yaw_limits_rad
        pitch, yaw = self.pitch_rad, self.yaw_rad
        for _ in range(count):  # the clamps inline: floats in, floats out (as _clamp)
            if self._rates is not None:
                new_pitch = pitch + self._rates[0] * dt_s
                new_yaw = yaw + self._rates[1] * dt_s
            else:
                max_p, max_y = cfg.max_pitch_rate_rad_s * dt_s, cfg.max_yaw_rate_rad_s * dt_s
                new_pitch = pitch + _clamp(self._target[0] - pitch, -max_p, max_p)
                new_yaw = yaw + _clamp(self._target[1] - yaw, -max_y, max_y)
            pitch = min(max(new_pitch, pitch_low), pitch_high)
            yaw = min(max(new_yaw, yaw_low), yaw_high)
        self.pitch_rad, self.yaw_rad = float(pitch), float(yaw)

    def pose(self, drone_position: np.ndarray, drone_quaternion_xyzw: np.ndarray) -> CameraPose:
        """Camera pose for a drone at ``drone_position`` (m) with attitude ``(x, y, z, w)``."""
        return self.pose_at(drone_position, drone_quaternion_xyzw, self.pitch_rad, self.yaw_rad)

    def pose_at(self, drone_position: np.ndarray, drone_quaternion_xyzw: np.ndarray,
                pitch_rad: float, yaw_rad: float) -> CameraPose:
        """Camera pose for a drone pose (m, ``(x, y, z, w)``) and gimbal angles (rad).

        :meth:`pose` with the current angles; recorded angles give the pose at an
        earlier time (the start of an exposure).
        """
        body = rotation_from_quaternion(drone_quaternion_xyzw)
        position = np.asarray(drone_position, dtype=np.float64) + body @ np.asarray(
            self.config.mount_offset_m
        )
        if self.config.stabilised:
            rotation = look_rotation(_wrap(heading_of(body) - yaw_rad), pitch_rad)
        else:
            rotation = body @ look_rotation(-yaw_rad, pitch_rad)
        return CameraPose(rotation=rotation, position=position)

    def state(self) -> dict[str, float]:
        """Current angles (rad) for frame metadata."""
        return {"pitch_rad": self.pitch_rad, "yaw_rad": self.yaw_rad}


@dataclass(frozen=True)
class CameraConfig:
    """The drone camera: image size, field of view, clip planes, gimbal, renderer policy.

    ``renderer`` ``"auto"`` is OpenGL when an EGL context can be made; otherwise
    TinyRenderer below 640x480, the EGL plugin at and above when it loaded (see
    :mod:`sim.render`). Pixels at the far plane (``far_m > near_m``) are sky.
    """

    width: int = spec(320, "Image width.", unit="px", low=2)
    height: int = spec(240, "Image height.", unit="px", low=2)
    hfov_rad: float = spec(math.radians(70.0), "Horizontal field of view.", unit="rad", low=0.0,
                           high=math.pi, low_open=True, high_open=True)
    near_m: float = spec(0.1, "Near clip plane of the renderer.", unit="m", low=0.0,
                         low_open=True)
    far_m: float = spec(600.0, "Far clip plane of the renderer (> near_m).", unit="m", low=0.0,
                        low_open=True)
    gimbal: GimbalConfig = spec_factory(GimbalConfig, "The gimbal.")
    renderer: RendererPolicy = spec("auto", "Renderer: OpenGL over EGL (gl), TinyRenderer "
                                            "(tiny), PyBullet's EGL plugin (egl), or auto (gl "
                                            "wherever an EGL context starts, else tiny, or egl "
                                            "at 640x480 and above).", choices=RENDERER_POLICIES)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.far_m <= self.near_m:
            invalid(self, "far_m", f"more than near_m ({self.near_m:g})")
        # check_fields leaves Literal annotations alone: the policy is checked as a str.
        check_argument(self.renderer, "CameraConfig.renderer", str, choices=RENDERER_POLICIES)

    @property
    def intrinsics(self) -> Intrinsics:
        """Pinhole intrinsics of this camera."""
        return Intrinsics(self.width, self.height, self.hfov_rad)


def needs_egl_plugin(config: CameraConfig) -> bool:
    """Whether a world built for this camera should load PyBullet's EGL plugin.

    Only when the policy may pick the plugin: ``"egl"``, or ``"auto"`` at 640x480
    and above where no OpenGL context can be made (:func:`sim.render.wants_egl`).
    """
    gl_available = config.renderer == "auto" and glrender.available()
    return wants_egl(config.renderer, config.width, config.height, gl_available)


@dataclass(frozen=True)
class View:
    """What the camera saw: its pose and the processed unlit render."""

    pose: CameraPose
    buffers: RenderBuffers


class GimbalCamera:
    """The gimbal camera under the drone.

    Parameters
    ----------
    config : CameraConfig

    Attributes
    ----------
    gimbal : Gimbal
        The pan/tilt state; command it with :meth:`Gimbal.set_angles` /
        :meth:`Gimbal.set_rates` and advance it with :meth:`Gimbal.step`.
    intrinsics : Intrinsics
    """

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.intrinsics = config.intrinsics
        self.gimbal = Gimbal(config.gimbal)
        self._gl: glrender.GLRenderer | None = None
        self._gl_world: weakref.ref | None = None

    def renderer_for(self, world: object) -> str:
        """The renderer this camera uses in ``world`` (see :func:`sim.render.choose_renderer`)."""
        egl_loaded = getattr(world, "egl_plugin", None) is not None
        policy = self.config.renderer
        gl_available = policy in ("auto", "gl") and glrender.available()
        return choose_renderer(policy, self.config.width, self.config.height, egl_loaded,
                               gl_available)

    def pose_in(self, world: object) -> CameraPose:
        """Camera pose now, from the drone state of ``world`` (a :class:`sim.world.World`)."""
        position, quaternion = world.drone.pose()  # type: ignore[attr-defined]
        return self.gimbal.pose(np.asarray(position), np.asarray(quaternion))

    def view(self, world: object) -> View:
        """Render the unlit scene of ``world`` from the camera's current pose."""
        pose = self.pose_in(world)
        cfg = self.config
        client = world.client  # type: ignore[attr-defined]
        renderer = self.renderer_for(world)
        if renderer == "gl":
            buffers = self._gl_renderer(world).render(pose, self.intrinsics, cfg.near_m,
                                                      cfg.far_m)
        else:
            buffers = render_view(client, pose, self.intrinsics, cfg.near_m, cfg.far_m, renderer)
        return View(pose=pose, buffers=buffers)

    def _gl_renderer(self, world: object) -> glrender.GLRenderer:
        """The camera's OpenGL renderer for ``world`` (made on first use, one per world)."""
        if self._gl is None or self._gl_world is None or self._gl_world() is not world:
            if self._gl is not None:
                self._gl.close()
            self._gl = glrender.GLRenderer(world.client,  # type: ignore[attr-defined]
                                           self.config.width, self.config.height,
                                           getattr(world, "assets", None))
            self._gl_world = weakref.ref(world)
        return self._gl
