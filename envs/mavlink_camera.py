"""The camera side of the MAVLink bridge: image-normalised boxes, track regions, geo estimate.

Conventions
-----------
* Pixel boxes are ``(x, y, w, h)`` in 0-based continuous image coordinates
  (:mod:`sim.camera`). MAVLink's camera-tracking values are *normalised*: x as a
  fraction of the image width (0 left, 1 right), y of the image height (0 top,
  1 bottom); the point radius is a fraction of the image width.
* World: ENU metres (x east, y north, z up, ground at z = 0). The geographic
  position of a world point is its east/north offset from the home origin
  (:class:`GeoOrigin`, default ArduPilot SITL's home), converted with
  :func:`pymavlink.mavextra.gps_offset`; altitude is the home altitude plus z
  (metres above mean sea level).

Geo estimate
------------
:func:`ground_point` intersects the ray through the tracked box centre with the
horizontal plane ``z = plane_height_m`` (the height of the tracked point above the
ground, e.g. half a car's height), using the camera pose (drone pose and gimbal
angles) and intrinsics. No estimate when the ray does not point below the plane or
the point is farther than :data:`MAX_GEO_RANGE_M`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink import mavextra

from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, spec
from sim.camera import CameraPose, Intrinsics

#: Farthest geo estimate reported, metres from the camera.
MAX_GEO_RANGE_M = 2000.0
#: Smallest region side the tracker is restarted on, pixels.
MIN_REGION_PX = 4.0


@dataclass(frozen=True)
class GeoOrigin:
    """Geographic position of the world origin (ENU ``(0, 0, 0)``)."""

    lat_deg: float = spec(-35.363261, "Latitude (WGS84; default: ArduPilot SITL's home, "
                                      "Canberra model airfield).", unit="deg", low=-89.0,
                          high=89.0)
    lon_deg: float = spec(149.165230, "Longitude (WGS84).", unit="deg", low=-180.0, high=180.0)
    alt_m: float = spec(584.0, "Altitude of the ground (z = 0) above mean sea level.",
                        unit="m")

    def __post_init__(self) -> None:
        check_fields(self)

    def to_geo(self, point_enu: np.ndarray) -> tuple[float, float, float]:
        """``(lat_deg, lon_deg, alt_m)`` of a world point (ENU metres)."""
        east, north, up = (float(v) for v in point_enu)
        lat, lon = mavextra.gps_offset(self.lat_deg, self.lon_deg, east, north)
        return lat, lon, self.alt_m + up


def normalised_box(box: np.ndarray, width: int, height: int) -> tuple[float, float, float, float]:
    """``(left, top, right, bottom)`` of a pixel box as image fractions, clipped to [0, 1]."""
    x, y, w, h = (float(v) for v in box)
    return (min(1.0, max(0.0, x / width)), min(1.0, max(0.0, y / height)),
            min(1.0, max(0.0, (x + w) / width)), min(1.0, max(0.0, (y + h) / height)))


class RegionError(InvalidValue):
    """A track command's region is unusable; ``param`` is the offending parameter (1-based).

    The message starts with ``paramN`` and fits a STATUSTEXT (50 characters) for short
    values.
    """

    def __init__(self, message: str, param: int) -> None:
        super().__init__(message)
        self.param = param


def _fraction(name: str, index: int, value: float) -> float:
    if not math.isfinite(value):
        raise RegionError(f"param{index} {name} is {value}, not a number", index)
    if not 0.0 <= value <= 1.0:
        raise RegionError(f"param{index} {name} {value:g} outside 0..1", index)
    return value


def rectangle_region(params: tuple[float, ...], width: int, height: int) -> np.ndarray:
    """Pixel box of ``MAV_CMD_CAMERA_TRACK_RECTANGLE`` params 1-4.

    Params: top-left x, top-left y, bottom-right x, bottom-right y (image fractions).

    Raises
    ------
    RegionError
        For NaN or out-of-range values, corners in the wrong order, or a region with a
        side below :data:`MIN_REGION_PX` pixels.
    """
    left = _fraction("top-left x", 1, params[0])
    top = _fraction("top-left y", 2, params[1])
    right = _fraction("bottom-right x", 3, params[2])
    bottom = _fraction("bottom-right y", 4, params[3])
    w, h = (right - left) * width, (bottom - top) * height
    if w < MIN_REGION_PX:
        raise RegionError(f"param3 width {w:.1f} px < {MIN_REGION_PX:g} px "
                          f"(x {left:g}..{right:g})", 3)
    if h < MIN_REGION_PX:
        raise RegionError(f"param4 height {h:.1f} px < {MIN_REGION_PX:g} px "
                          f"(y {top:g}..{bottom:g})", 4)
    return np.array([left * width, top * height, w, h])


def point_region(params: tuple[float, ...], width: int, height: int) -> np.ndarray:
    """Pixel box of ``MAV_CMD_CAMERA_TRACK_POINT`` params 1-3.

    Params: point x, point y (image fractions), radius (fraction of the image width).
    The box is the square of side ``2 radius width`` centred on the point, clipped to
    the image.

    Raises
    ------
    RegionError
        For NaN or out-of-range values or a square whose clipped side is below
        :data:`MIN_REGION_PX` pixels.
    """
    u = _fraction("point x", 1, params[0]) * width
    v = _fraction("point y", 2, params[1]) * height
    radius = _fraction("radius", 3, params[2]) * width
    left, top = max(0.0, u - radius), max(0.0, v - radius)
    right, bottom = min(float(width), u + radius), min(float(height), v + radius)
    if min(right - left, bottom - top) < MIN_REGION_PX:
        raise RegionError(f"param3 radius {params[2]:g}: {right - left:.1f} x "
                          f"{bottom - top:.1f} px < {MIN_REGION_PX:g} px", 3)
    return np.array([left, top, right - left, bottom - top])


def ground_point(box: np.ndarray, pose: CameraPose, intrinsics: Intrinsics,
                 plane_height_m: float) -> np.ndarray | None:
    """World point (ENU, m) where the ray through the box centre meets ``z = plane_height_m``.

    None when the ray does not descend to the plane or the point lies beyond
    :data:`MAX_GEO_RANGE_M`.
    """
    x, y, w, h = (float(v) for v in box)
    ray_camera = np.array([(x + 0.5 * w - intrinsics.cx) / intrinsics.fx,
                           (y + 0.5 * h - intrinsics.cy) / intrinsics.fy, 1.0])
    ray = pose.rotation @ ray_camera
    drop = plane_height_m - pose.position[2]
    if ray[2] >= 0.0 or drop >= 0.0:
        return None
    scale = drop / ray[2]
    if scale * float(np.linalg.norm(ray)) > MAX_GEO_RANGE_M:
        return None
    return pose.position + scale * ray


def horizontal_accuracy(point: np.ndarray, pose: CameraPose, height_error_m: float) -> float:
    """Horizontal error (m) of :func:`ground_point` for a plane height off by ``height_error_m``.

    It is the ray's run per metre of drop times that error.
    """
    offset = point - pose.position
    run = float(np.hypot(offset[0], offset[1]))
    return height_error_m * run / max(1e-9, float(-offset[2]))


@dataclass(frozen=True)
class CameraDescription:
    """What CAMERA_INFORMATION says about the simulated camera.

    ``focal_length_mm`` and ``sensor_*_mm`` describe a pinhole with the simulated
    intrinsics on a sensor of :data:`PIXEL_PITCH_UM` pixels.
    """

    vendor: str
    model: str
    width: int
    height: int
    focal_length_mm: float
    sensor_width_mm: float
    sensor_height_mm: float


#: Pixel pitch assumed for the physical sensor size, micrometres (a common small-sensor pitch).
PIXEL_PITCH_UM = 3.0


def describe_camera(intrinsics: Intrinsics, model: str) -> CameraDescription:
    """Vendor, model, resolution and focal length (mm) from the intrinsics."""
    pitch_mm = PIXEL_PITCH_UM * 1e-3
    return CameraDescription(vendor="adtrack", model=model, width=intrinsics.width,
                             height=intrinsics.height, focal_length_mm=intrinsics.fx * pitch_mm,
                             sensor_width_mm=intrinsics.width * pitch_mm,
                             sensor_height_mm=intrinsics.height * pitch_mm)
