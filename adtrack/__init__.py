"""ADTrack: target-aware dual filter learning for real-time anti-dark UAV tracking.

A faithful, fast Python implementation of ADTrack (Li, Fu, Ding, Ye, Lin;
ICRA 2021) and its journal all-day version, with the paper's ablation variants
down to BACF, plus an OPE evaluation toolkit (:mod:`adtrack.eval`).

Quick start::

    import adtrack
    tracker = adtrack.create("adtrack")          # or adtrack_ew, adtrack_e, bacf_e, bacf,
    tracker.init(frame, (x, y, w, h))           #    adtrack_allday
    result = tracker.update(next_frame)
    result.box, result.score, result.confidence

Frames are ``(H, W, 3)`` uint8 **RGB** (convert OpenCV's BGR first) or
``(H, W)`` uint8 gray; boxes are ``(x, y, w, h)`` in 0-based float pixels.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from adtrack.config import PlusConfig, TrackerConfig
from adtrack.errors import InvalidValue
from adtrack.plus import ADTrackPlus
from adtrack.presets import PRESETS
from adtrack.tracker import ADTrack, TrackResult

__all__ = [
    "PRESETS", "ADTrack", "ADTrackPlus", "PlusConfig", "TrackResult", "TrackerConfig", "create",
]


def create(name: str = "adtrack", **overrides: Any) -> ADTrack:
    """Build a tracker from a preset name, with optional field overrides.

    Parameters
    ----------
    name : str
        One of :data:`PRESETS`: ``adtrack`` (default, official ICRA code),
        ``adtrack_ew``, ``adtrack_e``, ``bacf_e``, ``bacf`` (paper Table III),
        ``adtrack_allday`` (journal dark/bright switch); ``adtrack_plus`` (ours, beyond
        the paper: :class:`adtrack.plus.ADTrackPlus`, ``docs/adtrack_plus.md``).
    **overrides
        :class:`TrackerConfig` fields to change, e.g. ``cn_table="CNnorm.mat"``.

    Raises
    ------
    ValueError
        For an unknown preset, an unknown field or an invalid value.
    """
    if name not in PRESETS:
        raise InvalidValue(f"unknown tracker preset {name!r}; choose one of {sorted(PRESETS)}")
    unknown = sorted(set(overrides) - set(TrackerConfig.field_names()))
    if unknown:
        raise InvalidValue(f"unknown TrackerConfig field(s) {unknown} for preset {name!r}")
    config = dataclasses.replace(PRESETS[name], **overrides)
    return ADTrack(config) if config.plus is None else ADTrackPlus(config)
