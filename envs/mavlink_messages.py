"""Outgoing messages of the MAVLink bridge, built from a loop step (nothing sent here).

Each function encodes one message with ``mav``, the bridge's pymavlink ``MAVLink``
encoder (its system / component ids and signing apply), and returns it for the bridge
to send: ``HEARTBEAT`` (:func:`heartbeat`), ``SET_POSITION_TARGET_LOCAL_NED``
(:func:`velocity_setpoint`, also the zero-velocity stop), ``CAMERA_TRACKING_IMAGE_STATUS``
(:func:`image_status`), ``CAMERA_TRACKING_GEO_STATUS`` (:func:`geo_status`) and
``CAMERA_INFORMATION`` (:func:`camera_information`). What each field holds is listed in
:mod:`envs.mavlink`; the image and geographic geometry is :mod:`envs.mavlink_camera`'s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from envs.loss import TrackStatus
from envs.mavlink_camera import (
    GeoOrigin,
    describe_camera,
    ground_point,
    horizontal_accuracy,
    normalised_box,
)
from envs.mavlink_config import BridgeConfig
from envs.mavlink_dialect import mavlink
from sim.control import MAVLINK_TYPE_MASK
from sim.targets import GROUND_KINDS

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop

#: ``CAMERA_TRACKING_STATUS_FLAGS`` per loss status; a stopped tracker is ``IDLE``.
TRACKING_FLAGS = {
    TrackStatus.TRACKING: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
    TrackStatus.UNCERTAIN: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
    # LOST: the tracker still runs and may re-acquire, the box is not trusted (NaN).
    TrackStatus.LOST: mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    | mavlink.CAMERA_TRACKING_STATUS_FLAGS_COASTING,
}
#: CAMERA_INFORMATION capability flags.
CAMERA_FLAGS = (mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
                | mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
                | mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_GEO_STATUS)


def boot_time_ms(step: LoopStep | None) -> int:
    """``time_boot_ms`` of ``step``: simulated milliseconds since the reset (0 before any)."""
    return 0 if step is None else round(step.time_s * 1000.0) & 0xFFFFFFFF


def heartbeat(mav: Any, is_camera: bool) -> Any:
    """``HEARTBEAT``: ``MAV_TYPE_CAMERA`` or ``MAV_TYPE_ONBOARD_CONTROLLER``, no autopilot."""
    kind = mavlink.MAV_TYPE_CAMERA if is_camera else mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    return mav.heartbeat_encode(kind, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                mavlink.MAV_STATE_ACTIVE)


def velocity_setpoint(mav: Any, config: BridgeConfig, time_ms: int, vx_forward: float,
                      vy_right: float, vz_down: float, yaw_rate: float) -> Any:
    """``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_BODY_NED`` to the configured target.

    Velocities in m/s (forward, right, down), ``yaw_rate`` in rad/s (positive clockwise
    from above); positions, accelerations and yaw are ignored (``MAVLINK_TYPE_MASK``).
    """
    return mav.set_position_target_local_ned_encode(
        time_ms, config.target_system, config.target_component,
        mavlink.MAV_FRAME_BODY_NED, MAVLINK_TYPE_MASK, 0.0, 0.0, 0.0,
        vx_forward, vy_right, vz_down, 0.0, 0.0, 0.0, 0.0, yaw_rate)


def image_status(mav: Any, step: LoopStep, tracking_mode: int) -> Any:
    """``CAMERA_TRACKING_IMAGE_STATUS`` of ``step``: the box as image fractions, NaN if none.

    ``tracking_mode`` is the ``CAMERA_TRACKING_MODE`` the track was last started in.
    """
    nan = math.nan
    if step.track is None:  # stopped (or no tracker at all)
        return mav.camera_tracking_image_status_encode(
            mavlink.CAMERA_TRACKING_STATUS_FLAGS_IDLE, mavlink.CAMERA_TRACKING_MODE_NONE,
            mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS, nan, nan, nan, nan, nan, nan, nan)
    flags = TRACKING_FLAGS[step.status]
    box = None if step.status == TrackStatus.LOST or step.track is None else step.track.box
    if box is None:
        values = (nan,) * 7
    else:
        width, height = step.image.shape[1], step.image.shape[0]
        left, top, right, bottom = normalised_box(box, width, height)
        radius = 0.5 * max(box[2], box[3]) / width
        values = (0.5 * (left + right), 0.5 * (top + bottom), radius, left, top, right,
                  bottom)
    return mav.camera_tracking_image_status_encode(
        flags, tracking_mode, mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS, *values)


def geo_height(config: BridgeConfig, loop: PursuitLoop) -> float | None:
    """Height of the tracked point above the ground, metres; None: no geo status.

    :attr:`BridgeConfig.geo_height_m` if given, else half the box height of a ground
    target (None for a flying one or with ``geo_status`` off).
    """
    if not config.geo_status:
        return None
    if config.geo_height_m is not None:
        return config.geo_height_m
    target = loop.world.targets[0]
    return float(target.half_extents[2]) if target.kind in GROUND_KINDS else None


def geo_status(mav: Any, loop: PursuitLoop, step: LoopStep, height: float | None,
               origin: GeoOrigin) -> Any | None:
    """``CAMERA_TRACKING_GEO_STATUS`` of ``step``, or None when the target cannot be placed.

    The target is the box centre's ray on the plane ``height`` metres above the ground
    (:func:`envs.mavlink_camera.ground_point`), as lat/lon around ``origin``.
    """
    if height is None or step.track is None or step.status == TrackStatus.LOST:
        return None
    pose = loop.session.camera.pose_in(loop.world)
    point = ground_point(np.asarray(step.track.box), pose, loop.intrinsics, height)
    if point is None:
        return None
    lat, lon, alt = origin.to_geo(point)
    nan = math.nan
    flags = TRACKING_FLAGS[step.status]
    return mav.camera_tracking_geo_status_encode(
        flags, round(lat * 1e7), round(lon * 1e7), alt,
        horizontal_accuracy(point, pose, max(height, 0.5)), max(height, 0.5),
        nan, nan, nan, nan, float(np.linalg.norm(point - pose.position)), nan, nan)


def camera_information(mav: Any, loop: PursuitLoop, time_ms: int) -> Any:
    """``CAMERA_INFORMATION`` of ``loop``'s night camera, with the tracking capabilities."""
    info = describe_camera(loop.intrinsics, f"night camera ({loop.tracker_name})")
    return mav.camera_information_encode(
        time_ms, list(info.vendor.encode().ljust(32, b"\0")[:32]),
        list(info.model.encode().ljust(32, b"\0")[:32]), 0, info.focal_length_mm,
        info.sensor_width_mm, info.sensor_height_mm, info.width, info.height, 0,
        CAMERA_FLAGS, 0, b"")
