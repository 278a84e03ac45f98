"""The ``frames.csv`` rows of a closed-loop run's per-frame records.

A :class:`envs.records.FrameRecord` (re-exported here with :func:`record_of` and
:func:`pair_iou`) is what the runner keeps of one :class:`envs.loop.LoopStep`; this
module writes it as one CSV row (:data:`CSV_COLUMNS`, :func:`csv_row`).
"""

from __future__ import annotations

import math

import numpy as np

from envs.loop import STAGES
from envs.records import FrameRecord, pair_iou, record_of

__all__ = ["CSV_COLUMNS", "FrameRecord", "csv_row", "pair_iou", "record_of"]

# ----------------------------------------------------------------------------- CSV

#: Columns of ``frames.csv``.
CSV_COLUMNS = (
    "frame", "time_s",
    "gt_x", "gt_y", "gt_w", "gt_h", "visibility",
    "track_x", "track_y", "track_w", "track_h", "confidence", "status", "iou",
    "drone_x_m", "drone_y_m", "drone_z_m", "drone_roll_rad", "drone_pitch_rad", "drone_yaw_rad",
    "drone_vx_mps", "drone_vy_mps", "drone_vz_mps", "gimbal_pitch_rad", "gimbal_yaw_rad",
    "sp_forward_mps", "sp_right_mps", "sp_down_mps", "sp_yaw_rate_rad_s", "servo_mode",
    "crashed",
    *(f"{name}_ms" for name in STAGES),
)


def _cell(value: object) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)  # type: ignore[arg-type]
    return "" if not math.isfinite(number) else repr(round(number, 6))


def csv_row(record: FrameRecord) -> list[str]:
    """One ``frames.csv`` row, in :data:`CSV_COLUMNS` order."""
    values: list[object] = [record.frame, record.time_s, *record.truth_box, record.visibility,
                            *record.track_box, record.confidence, record.status, record.iou,
                            *record.position, *record.euler, *record.velocity, *record.gimbal,
                            *record.setpoint, record.servo_mode, int(record.crashed),
                            *(record.stage_ms[name] for name in STAGES)]
    return [_cell(v) for v in values]
