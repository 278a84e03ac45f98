"""What is kept of one closed-loop frame: a :class:`FrameRecord` per :class:`envs.loop.LoopStep`.

Boxes in 0-based pixels, world ENU metres, setpoints in the body-yaw frame
(:mod:`sim.control`), stage times in milliseconds. The runner writes them as
``frames.csv`` rows (:mod:`scenarios.records`); the HUD (:mod:`envs.hud`) draws them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from adtrack.errors import InvalidValue
from envs.loop import STAGES
from envs.loss import TrackStatus


@dataclass(frozen=True)
class FrameRecord:
    """What the runner keeps of one camera frame (0-based pixels, SI units).

    Attributes
    ----------
    frame : int
        Camera frame index.
    time_s : float
        Simulated time, seconds.
    truth_box, track_box : (4,) float
        ``(x, y, w, h)`` of the target's visible pixels / of the tracker; NaN when absent.
    visibility : float
        Unoccluded, in-frame fraction of the target's silhouette, [0, 1].
    confidence : float
        Tracker confidence (NaN without a tracker).
    status : str
        ``"tracking"``, ``"uncertain"`` or ``"lost"``.
    iou : float
        IoU of ``track_box`` with ``truth_box``; NaN without ground truth.
    position : (3,) float
        Drone position, world ENU, metres.
    euler : (3,) float
        Drone (roll, pitch, yaw), NED aerospace ZYX, radians.
    velocity : (3,) float
        Drone velocity, world ENU, m/s.
    gimbal : (2,) float
        Gimbal (pitch, yaw), radians (see :mod:`sim.camera`).
    setpoint : (4,) float
        ``(vx_forward, vy_right, vz_down)`` m/s and ``yaw_rate`` rad/s (:mod:`sim.control`).
    servo_mode : str
        ``"track"``, ``"hold"`` or ``"search"`` (empty without a controller).
    crashed : bool
        The drone touched the ground or an obstacle.
    stage_ms : dict of str to float
        Wall milliseconds of the loop stages of this frame (:data:`STAGES`).
    """

    frame: int
    time_s: float
    truth_box: tuple[float, float, float, float]
    track_box: tuple[float, float, float, float]
    visibility: float
    confidence: float
    status: str
    iou: float
    position: tuple[float, float, float]
    euler: tuple[float, float, float]
    velocity: tuple[float, float, float]
    gimbal: tuple[float, float]
    setpoint: tuple[float, float, float, float]
    servo_mode: str
    crashed: bool
    stage_ms: dict[str, float]


def _tuple(values: object, size: int) -> tuple[float, ...]:
    if values is None:
        return (math.nan,) * size
    out = tuple(float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1))
    if len(out) != size:
        raise InvalidValue(f"expected {size} values, got {values!r}")
    return out


def pair_iou(track_box: Sequence[float], truth_box: Sequence[float]) -> float:
    """IoU of two ``(x, y, w, h)`` boxes; NaN when the truth box is NaN, 0 for a NaN track.

    :func:`adtrack.eval.metrics.iou` of one pair in scalar arithmetic (the same
    operations in the same order, so the same value to the last bit, sign of zero
    included): NaN unless the truth box is finite with ``w, h > 0``; 0 when the track
    has a NaN; the track's negative sizes count as 0.
    """
    gx, gy, gw, gh = (float(v) for v in truth_box)
    if not (gw > 0.0 and gh > 0.0 and math.isfinite(gx) and math.isfinite(gy)
            and math.isfinite(gw) and math.isfinite(gh)):
        return math.nan
    px, py, pw, ph = (float(v) for v in track_box)
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pw)
            and math.isfinite(ph)):
        return 0.0
    left, top = max(px, gx), max(py, gy)
    right, bottom = min(px + pw, gx + gw), min(py + ph, gy + gh)
    inter = max(right - left, 0.0) * max(bottom - top, 0.0)
    union = max(pw, 0.0) * max(ph, 0.0) + gw * gh - inter
    return inter / union


def record_of(step: Any) -> FrameRecord:
    """The :class:`FrameRecord` of an :class:`envs.loop.LoopStep` (IoU against the visible box).

    The IoU is the loop's own ``step.iou`` (computed once per frame, against the same
    visible box); only a frame without a track box, where the loop leaves NaN, is scored
    here by :func:`pair_iou` (0 when the target is visible, NaN when it is not).
    """
    truth = step.truth
    track = step.track
    truth_box = _tuple(truth.visible_box, 4)
    track_box = _tuple(None if track is None else track.box, 4)
    iou = pair_iou(track_box, truth_box) if track is None else float(step.iou)
    drone = step.drone
    setpoint = step.setpoint
    return FrameRecord(
        frame=int(step.index),
        time_s=float(step.time_s),
        truth_box=truth_box,  # type: ignore[arg-type]
        track_box=track_box,  # type: ignore[arg-type]
        visibility=float(truth.visibility),
        confidence=math.nan if track is None else float(track.confidence),
        status=TrackStatus.parse(step.status).label,
        iou=iou,
        position=_tuple(drone.position, 3),  # type: ignore[arg-type]
        euler=_tuple(drone.euler, 3),  # type: ignore[arg-type]
        velocity=_tuple(drone.velocity, 3),  # type: ignore[arg-type]
        gimbal=(float(step.gimbal_pitch_rad), float(step.gimbal_yaw_rad)),
        setpoint=(setpoint.vx_forward, setpoint.vy_right, setpoint.vz_down, setpoint.yaw_rate),
        servo_mode=step.servo_mode or "",
        crashed=bool(step.crashed),
        stage_ms={name: float(step.stage_ms.get(name, 0.0)) for name in STAGES},
    )
