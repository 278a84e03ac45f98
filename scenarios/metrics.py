"""The metrics of a closed-loop run (``metrics.json``), computed from its frame records."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from adtrack.errors import InvalidValue
from adtrack.eval.metrics import score_sequence
from envs.loss import TrackStatus, ground_truth_lost, score_loss_detection
from scenarios.records import STAGES, FrameRecord

if TYPE_CHECKING:
    from scenarios.schema import SuccessSection

#: IoU at or above which a frame counts as locked.
LOCK_IOU = 0.3
#: Ground-truth loss: IoU below this (a frame without ground truth counts as 0) ...
LOSS_IOU = 0.1
#: ... for at least this many seconds (:func:`envs.loss.ground_truth_lost`).
LOSS_MIN_S = 0.5
#: Statuses that flag a loss (the loss detector's warning or verdict).
FLAGGING_STATUSES = (TrackStatus.UNCERTAIN.label, TrackStatus.LOST.label)


@dataclass(frozen=True)
class LossEpisode:
    """One ground-truth loss: a run of frames with IoU < 0.1 lasting at least 0.5 s.

    Attributes
    ----------
    start_frame : int
        Camera frame index of its first frame.
    start_s : float
        Simulated time of its first frame, seconds.
    duration_s : float
        Frames in the run times the frame period, seconds.
    hidden_s : float
        Frames in it without ground truth (target hidden or out of view) times the
        frame period, seconds.
    flagged_at_s : float or None
        Time of its first frame with status ``uncertain`` or ``lost``; None if the
        status stayed ``tracking`` throughout.
    visible_at_s : float or None
        Time of the first frame with ground truth after its last hidden frame (its
        start when no frame was hidden); None when the target is still hidden at the
        end of the run.
    recovered_at_s : float or None
        Time of the first frame at or after its end with IoU >= 0.3 (lock regained);
        None if never within the run.
    """

    start_frame: int
    start_s: float
    duration_s: float
    hidden_s: float
    flagged_at_s: float | None
    visible_at_s: float | None
    recovered_at_s: float | None

    @property
    def flagged(self) -> bool:
        """The loss detector flagged it (status uncertain or lost on one of its frames)."""
        return self.flagged_at_s is not None

    @property
    def recovery_s(self) -> float | None:
        """Seconds from the target being visible again to lock regained (None: never)."""
        if self.visible_at_s is None or self.recovered_at_s is None:
            return None
        return self.recovered_at_s - self.visible_at_s

    def to_dict(self) -> dict[str, Any]:
        """The episode, JSON-ready (with ``flagged`` and ``recovery_s``)."""
        return {**asdict(self), "flagged": self.flagged, "recovery_s": self.recovery_s}


def loss_episodes(records: Sequence[FrameRecord], frame_period_s: float) -> list[LossEpisode]:
    """The ground-truth losses of a run, in time order (see :class:`LossEpisode`)."""
    ious = np.array([r.iou for r in records], dtype=np.float64)
    lost = ground_truth_lost(ious, frame_period_s, LOSS_IOU, LOSS_MIN_S)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], lost.view(np.int8), [0]))))
    hidden = ~np.isfinite(ious)
    locked = np.nan_to_num(ious, nan=0.0) >= LOCK_IOU
    episodes = []
    for start, stop in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        span = records[start:stop]
        flagged = next((r.time_s for r in span if r.status in FLAGGING_STATUSES), None)
        hidden_here = np.flatnonzero(hidden[start:stop])
        visible: int | None = start
        if hidden_here.size:
            after = start + int(hidden_here[-1]) + 1
            visible = next((k for k in range(after, len(records)) if not hidden[k]), None)
        regained = next((k for k in range(stop, len(records)) if locked[k]), None)
        episodes.append(LossEpisode(
            start_frame=records[start].frame, start_s=records[start].time_s,
            duration_s=(stop - start) * frame_period_s,
            hidden_s=hidden_here.size * frame_period_s, flagged_at_s=flagged,
            visible_at_s=None if visible is None else records[visible].time_s,
            recovered_at_s=None if regained is None else records[regained].time_s))
    return episodes


def summarise(records: Sequence[FrameRecord], frame_period_s: float, success: SuccessSection,
              loop_wall_s: float, stage_extra_ms: dict[str, float] | None = None
              ) -> dict[str, Any]:
    """The metrics of a run.

    Parameters
    ----------
    records : sequence of FrameRecord
        Every scored frame (the frames after the tracker's initialisation frame).
    frame_period_s : float
        Camera frame period, seconds.
    success : SuccessSection
        Pass/fail criteria.
    loop_wall_s : float
        Wall-clock seconds spent in the loop's steps (camera frame to setpoint).
    stage_extra_ms : dict or None
        Mean per-frame milliseconds of runner stages to report next to the loop's
        (e.g. ``video``).

    Returns
    -------
    dict
        ``frames``; ``duration_s`` (simulated); ``lock_fraction`` (frames with IoU >=
        0.3 over all frames; a frame without ground truth counts as IoU 0);
        ``first_loss_s`` (start time of the first ground-truth loss, IoU < 0.1 for
        >= 0.5 s, null if none); ``longest_loss_s`` (longest such loss, seconds, 0 if
        none); ``loss_episodes`` (every such loss, :meth:`LossEpisode.to_dict`);
        ``mean_iou`` (same IoU convention); ``dp`` (centre
        error <= 20 px), ``norm_dp`` (normalised precision: centre error over the
        ground-truth width and height, at most 0.2, the same at every resolution) and
        ``auc`` (success-plot area) over the frames with ground truth (OPE convention,
        :mod:`adtrack.eval.metrics`; a frame without a track box counts as a miss);
        ``visible_fraction``;
        ``loss_detection`` (precision/recall of status ``lost`` against the
        ground-truth loss, :func:`envs.loss.score_loss_detection`); ``status_counts``;
        ``crashed_at_s`` (time of the first frame with the drone touching the ground or
        an obstacle, null if none); ``camera_fps`` (frames per wall second of the
        loop); ``realtime_factor`` (simulated over wall seconds); ``stage_ms`` (mean per frame of
        :data:`STAGES`, the extra stages and their ``loop_total``); ``success``.
    """
    if not records:
        raise InvalidValue("a run needs at least one scored frame")
    ious = np.array([r.iou for r in records])
    scored = np.nan_to_num(ious, nan=0.0)
    lost = ground_truth_lost(ious, frame_period_s, LOSS_IOU, LOSS_MIN_S)
    times = np.array([r.time_s for r in records])
    first_loss = float(times[np.argmax(lost)]) if lost.any() else None
    crashes = [r.time_s for r in records if r.crashed]
    scores = score_sequence(np.array([r.track_box for r in records]),
                            np.array([r.truth_box for r in records]))
    statuses = [r.status for r in records]
    loss = score_loss_detection(statuses, ious, frame_period_s, LOSS_IOU, LOSS_MIN_S).to_dict()
    episodes = loss_episodes(records, frame_period_s)
    n = len(records)
    stage = {name: float(np.mean([r.stage_ms[name] for r in records])) for name in STAGES}
    stage["loop_total"] = 1e3 * loop_wall_s / n
    stage.update(stage_extra_ms or {})
    lock = float(np.mean(scored >= LOCK_IOU))
    mean_iou = float(np.mean(scored))
    checks: dict[str, dict[str, float | bool | None]] = {
        "min_lock_fraction": {"required": success.min_lock_fraction, "value": lock,
                              "passed": lock >= success.min_lock_fraction},
        "min_mean_iou": {"required": success.min_mean_iou, "value": mean_iou,
                         "passed": mean_iou >= success.min_mean_iou},
    }
    if success.max_first_loss_s is not None:
        checks["max_first_loss_s"] = {
            "required": success.max_first_loss_s, "value": first_loss,
            "passed": first_loss is None or first_loss <= success.max_first_loss_s}
    return {
        "frames": n,
        "duration_s": n * frame_period_s,
        "lock_fraction": lock,
        "first_loss_s": first_loss,
        "longest_loss_s": max((e.duration_s for e in episodes), default=0.0),
        "loss_episodes": [e.to_dict() for e in episodes],
        "mean_iou": mean_iou,
        "dp": _finite(scores.dp),
        "norm_dp": _finite(scores.norm_dp),
        "auc": _finite(scores.auc),
        "visible_fraction": float(np.mean(np.isfinite(ious))),
        "loss_detection": loss,
        "status_counts": {s.label: statuses.count(s.label) for s in TrackStatus},
        "crashed_at_s": crashes[0] if crashes else None,
        "camera_fps": n / loop_wall_s if loop_wall_s > 0 else None,
        "realtime_factor": n * frame_period_s / loop_wall_s if loop_wall_s > 0 else None,
        "stage_ms": stage,
        "success": {"passed": all(c["passed"] for c in checks.values()), "checks": checks},
    }


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
