"""Track-loss detection from the tracker's confidence, and its scoring against ground truth.

Status per camera frame (:class:`TrackStatus`)
----------------------------------------------
``TRACKING``
    The confidence is at least ``uncertain_below``.
``UNCERTAIN``
    The confidence is below ``uncertain_below``, or below ``lost_below`` for
    less than ``lost_after_s``.
``LOST``
    The confidence has stayed below ``lost_below`` for ``lost_after_s`` (or the
    tracked box left the image). It stays ``LOST`` until the confidence has been
    at least ``recover_above`` for ``recover_after_s``; then it is ``TRACKING``.

Durations are counted in frames: ``n = max(1, ceil(duration / frame_period))``
consecutive frames (so 0.2 s at 25 Hz is 5 frames, 0 s is one frame).
A confidence that is not finite counts as 0. A frame the tracker failed on
(:meth:`LossDetector.fail`: it raised, or returned a non-finite or off-image
box) is ``LOST`` at once.

Confidence level
----------------
The thresholds are in units of the tracker's confidence *level*, its typical
confidence while tracking well: the detector compares ``confidence / level``.
A tracker that declares its level (:func:`adtrack.interface.confidence_level`;
ADTrack, whose confidence is already normalised to ~1, and the OpenCV adapters
declare 1.0, so their statuses are those of the raw confidence) is used as is.
For any other tracker (e.g. dlib's PSR) the level is calibrated after each
start of a track: it is the median of its finite confidences over the first
``calibration_frames`` frames, the running median of the frames so far
standing in until then (so those frames read about 1; their thresholds are
fractions of it whatever ``calibrated_scale``). A calibrated level that
is not > 0 (a tracker that never reported confidence) makes every frame count
as confidence 0. :meth:`LossDetector.calibration` reports the level, its
spread (median absolute deviation over the level) and where it came from.

How far below a calibrated level the thresholds lie (``calibrated_scale``):

``"mad"`` (default)
    In robust standard deviations of the calibration frames, ``sigma = 1.4826 *
    MAD`` clipped to ``[min_sigma * level, level / mad_scale]``: the detector
    compares ``1 - (level - confidence) / (mad_scale * sigma)``, so a threshold
    ``t`` lies ``(1 - t) * mad_scale`` sigmas below the level (``lost_below`` 0.4
    and ``mad_scale`` 6: 3.6 sigma), and never further below it than as a fraction
    of the level (a widely scattered calibration falls back to ``"level"``). A
    confidence such as a PSR does not fall towards 0 on a loss (the PSR of a
    response without the target is that of noise, about 4), so fractions of its
    level mean little; its scatter while tracking does.
``"level"``
    As fractions of the level, like a declared one: ``confidence / level``.

Scoring (:func:`score_loss_detection`)
--------------------------------------
The ground truth marks a frame *lost* when it lies in a run of consecutive
frames with IoU < ``iou_threshold`` (0.1) lasting at least ``min_duration_s``
(0.5 s, i.e. ``ceil(0.5 / frame_period)`` frames). Frames without a ground-truth
box (target hidden or out of view) have IoU NaN and count as IoU 0: no tracker
box can overlap a target the camera does not see. A frame is *detected lost*
when its status is ``LOST``. Precision and recall are frame-level:
``precision = |detected & lost| / |detected|``, ``recall = |detected & lost| / |lost|``,
None when the denominator is 0.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_argument, check_fields, from_mapping, invalid, spec


class TrackStatus(enum.IntEnum):
    """Per-frame track status (integer codes, used as the Discrete observation)."""

    TRACKING = 0
    UNCERTAIN = 1
    LOST = 2

    @property
    def label(self) -> str:
        """Lower-case name (``"tracking"``, ``"uncertain"``, ``"lost"``)."""
        return self.name.lower()

    @classmethod
    def parse(cls, value: object) -> TrackStatus:
        """A status from a :class:`TrackStatus`, its integer code or its label.

        Raises
        ------
        ValueError
            For anything else (the message lists the labels).
        """
        if isinstance(value, str):
            for status in cls:
                if status.label == value:
                    return status
        elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            try:
                return cls(int(value))
            except ValueError:
                pass
        raise InvalidValue(f"track status must be one of {[s.label for s in cls]} "
                         f"or 0..{len(cls) - 1}, got {value!r}")


#: Median absolute deviation to standard deviation for normally distributed values.
MAD_TO_SIGMA = 1.4826


def frames_for(duration_s: float, frame_period_s: float) -> int:
    """Consecutive frames that make up ``duration_s``: ``max(1, ceil(duration / period))``."""
    return max(1, math.ceil(duration_s / frame_period_s - 1e-9))


@dataclass(frozen=True)
class LossConfig:
    """Thresholds of :class:`LossDetector` (see the module docstring).

    All thresholds are fractions of the tracker's confidence level.

    Notes
    -----
    The defaults come from the ADTrack confidence in closed-loop runs of the
    eight built-in scenarios (seed 0, IBVS, 320x240): on frames with IoU >= 0.3 its
    5th percentile was 0.42-0.86 per scenario, on frames with IoU < 0.1 its median
    0.3-0.5, except where the tracker sat on another object with a high confidence
    (moonless_spotlight), which no confidence threshold detects. Replayed on those
    runs' confidences, these defaults score frame-level precision 1.00 and recall
    0.67 (0.26 with moonless_spotlight); 0.3 for 0.2 s scored 0.04 (0.01). Lower
    thresholds declare losses during hard but held turns, and a declared loss makes
    the servo coast and then search.
    """

    uncertain_below: float = spec(0.55, "Confidence below which a frame is at least "
                                        "UNCERTAIN.", low=0.0)
    lost_below: float = spec(0.4, "Confidence below which frames count towards LOST "
                                  "(<= uncertain_below).", low=0.0)
    lost_after_s: float = spec(0.3, "How long the confidence must stay below lost_below to "
                                    "declare LOST.", unit="s", low=0.0)
    recover_above: float = spec(0.55, "Confidence needed to leave LOST (>= lost_below).",
                                low=0.0)
    recover_after_s: float = spec(0.2, "How long it must stay at or above recover_above.",
                                  unit="s", low=0.0)
    calibration_frames: int = spec(10, "Frames after the start of a track over which the "
                                       "confidence level of a tracker that declares none is "
                                       "measured.", unit="frames", low=1)
    calibrated_scale: str = spec("mad", "Unit of the thresholds for a calibrated level: "
                                        "'mad' (robust standard deviations of the calibration "
                                        "frames) or 'level' (fractions of the level).",
                                 choices=("mad", "level"))
    mad_scale: float = spec(6.0, "With calibrated_scale 'mad': robust standard deviations "
                                 "below the level per unit of (1 - threshold).", low=0.0,
                            low_open=True)
    min_sigma: float = spec(0.05, "With calibrated_scale 'mad': least robust standard "
                                  "deviation, as a fraction of the level.", low=0.0,
                            low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.lost_below > self.uncertain_below:
            invalid(self, "lost_below", f"at most uncertain_below ({self.uncertain_below:g})")
        if self.recover_above < self.lost_below:
            invalid(self, "recover_above", f"at least lost_below ({self.lost_below:g})")
        if self.min_sigma * self.mad_scale > 1.0:
            invalid(self, "min_sigma", f"at most 1 / mad_scale ({1.0 / self.mad_scale:g})")

    @classmethod
    def from_mapping(cls, values: dict[str, object]) -> LossConfig:
        """Build from a mapping of field names (unknown keys raise, listing the known ones)."""
        return from_mapping(cls, values)


class LossDetector:
    """Per-frame :class:`TrackStatus` from the tracker confidence.

    Parameters
    ----------
    config : LossConfig
    frame_period_s : float
        Camera frame period, seconds (> 0).
    """

    def __init__(self, config: LossConfig, frame_period_s: float) -> None:
        if not isinstance(config, LossConfig):
            raise InvalidType(f"config must be a LossConfig, got {type(config).__name__}")
        period = check_argument(frame_period_s, "LossDetector.frame_period_s", unit="s",
                                low=0.0, low_open=True)
        self.config = config
        self._lost_frames = frames_for(config.lost_after_s, period)
        self._recover_frames = frames_for(config.recover_after_s, period)
        self.reset()

    def reset(self, level: float | None = 1.0) -> None:
        """Start a new track (status ``TRACKING``).

        Parameters
        ----------
        level : float or None
            The tracker's declared confidence level (> 0), or None to calibrate it
            from the coming frames (see the module docstring).
        """
        if level is not None and not (math.isfinite(level) and level > 0):
            raise InvalidValue(f"confidence level must be a finite number > 0 or None, "
                             f"got {level!r}")
        self.status = TrackStatus.TRACKING
        self._low = 0
        self._high = 0
        self._level = level
        self._declared = level is not None
        self._samples: list[float] = []
        self._sigma = 0.0

    def calibration(self) -> dict[str, float | int | bool | None]:
        """The confidence level in use, JSON-ready.

        ``level`` (None while none is known), ``declared`` (by the tracker) or calibrated
        over ``frames`` frames with ``spread`` (median absolute deviation / level) and
        ``sigma`` (the robust standard deviation the thresholds use / level, None unless
        ``calibrated_scale`` is ``"mad"``); both None when declared.
        """
        spread = sigma = None
        if self._samples and self._level is not None and self._level > 0:
            samples = np.asarray(self._samples)
            spread = float(np.median(np.abs(samples - self._level)) / self._level)
            if self.config.calibrated_scale == "mad":
                sigma = self._sigma / self._level
        return {"level": self._level, "declared": self._declared,
                "frames": len(self._samples), "spread": spread, "sigma": sigma}

    def _normalised(self, c: float, finite: bool) -> float:
        """``c`` against the level (module docstring), calibrating it on the first frames."""
        cfg = self.config
        if not self._declared and len(self._samples) < cfg.calibration_frames:
            if finite:
                self._samples.append(c)
            if self._samples:
                samples = np.asarray(self._samples)
                self._level = float(np.median(samples))
                mad = float(np.median(np.abs(samples - self._level)))
                self._sigma = min(max(MAD_TO_SIGMA * mad, cfg.min_sigma * self._level),
                                  self._level / cfg.mad_scale)
            else:
                self._level = None
        if self._level is None or self._level <= 0:
            return 0.0
        if self._declared or cfg.calibrated_scale == "level" or \
                len(self._samples) < cfg.calibration_frames:
            return c / self._level
        return 1.0 - (self._level - c) / (cfg.mad_scale * self._sigma)

    def update(self, confidence: float, in_image: bool = True) -> TrackStatus:
        """Status of the next frame.

        Parameters
        ----------
        confidence : float
            Tracker confidence of this frame (about the level while tracking, falling
            towards 0 on loss).
        in_image : bool
            False when the tracked box lies entirely outside the image; counts as
            confidence 0.
        """
        cfg = self.config
        finite = math.isfinite(confidence)
        c = self._normalised(float(confidence) if in_image and finite else 0.0,
                             finite and in_image)
        self._low = self._low + 1 if c < cfg.lost_below else 0
        self._high = self._high + 1 if c >= cfg.recover_above else 0
        if self.status == TrackStatus.LOST:
            if self._high >= self._recover_frames:
                self.status = TrackStatus.TRACKING
        elif self._low >= self._lost_frames:
            self.status = TrackStatus.LOST
        else:
            self.status = TrackStatus.UNCERTAIN if c < cfg.uncertain_below else \
                TrackStatus.TRACKING
        return self.status

    def fail(self) -> TrackStatus:
        """Status of a frame the tracker failed on: ``LOST`` at once.

        The frame counts as confidence 0; recovery needs ``recover_after_s`` of good frames.
        """
        self._low += 1
        self._high = 0
        self.status = TrackStatus.LOST
        return self.status


@dataclass(frozen=True)
class LossScores:
    """Frame-level scores of loss detection (see the module docstring).

    Attributes
    ----------
    precision, recall : float or None
        None when no frame was detected lost (precision) or none is truly lost (recall).
    detected_frames : int
        Frames with status ``LOST``.
    lost_frames : int
        Frames the ground truth marks lost.
    hit_frames : int
        Frames both detected and truly lost.
    """

    precision: float | None
    recall: float | None
    detected_frames: int
    lost_frames: int
    hit_frames: int

    def to_dict(self) -> dict[str, float | int | None]:
        """The scores, JSON-ready."""
        return {"precision": self.precision, "recall": self.recall,
                "detected_frames": self.detected_frames, "lost_frames": self.lost_frames,
                "hit_frames": self.hit_frames}


def ground_truth_lost(ious: Sequence[float] | np.ndarray, frame_period_s: float,
                      iou_threshold: float = 0.1, min_duration_s: float = 0.5) -> np.ndarray:
    """Frames in runs of IoU < ``iou_threshold`` lasting at least ``min_duration_s``.

    Parameters
    ----------
    ious : (N,) float
        Per-frame IoU of the track with the ground truth; NaN (no ground truth) counts as 0.
    frame_period_s : float
        Camera frame period, seconds.
    iou_threshold, min_duration_s : float
        Loss definition (IoU below this for at least this long, seconds).

    Returns
    -------
    (N,) bool
    """
    period = check_argument(frame_period_s, "ground_truth_lost.frame_period_s", low=0.0,
                            low_open=True)
    check_argument(iou_threshold, "ground_truth_lost.iou_threshold", low=0.0, high=1.0)
    check_argument(min_duration_s, "ground_truth_lost.min_duration_s", low=0.0)
    values = np.asarray(ious, dtype=np.float64)
    if values.ndim != 1:
        raise InvalidValue(f"ious must be one-dimensional, got shape {values.shape}")
    low = np.nan_to_num(values, nan=0.0) < iou_threshold
    need = frames_for(min_duration_s, period)
    out = np.zeros_like(low)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], low.view(np.int8), [0]))))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start >= need:
            out[start:stop] = True
    return out


def score_loss_detection(statuses: Sequence[object], ious: Sequence[float] | np.ndarray,
                         frame_period_s: float, iou_threshold: float = 0.1,
                         min_duration_s: float = 0.5) -> LossScores:
    """Precision and recall of ``LOST`` statuses against the ground-truth loss.

    Parameters
    ----------
    statuses : (N,) sequence of TrackStatus, int codes or labels
        Per-frame status of the loss detector.
    ious : (N,) float
        Per-frame IoU with the ground truth (NaN where there is none).
    frame_period_s, iou_threshold, min_duration_s : float
        See :func:`ground_truth_lost`.

    Raises
    ------
    ValueError
        For unknown statuses or lengths that differ.
    """
    lost = ground_truth_lost(ious, frame_period_s, iou_threshold, min_duration_s)
    detected = np.array([TrackStatus.parse(s) == TrackStatus.LOST for s in statuses], dtype=bool)
    if detected.shape != lost.shape:
        raise InvalidValue(f"statuses and ious must have the same length, got {detected.size} "
                         f"and {lost.size}")
    hits = int(np.count_nonzero(detected & lost))
    n_det, n_lost = int(np.count_nonzero(detected)), int(np.count_nonzero(lost))
    return LossScores(
        precision=hits / n_det if n_det else None,
        recall=hits / n_lost if n_lost else None,
        detected_frames=n_det, lost_frames=n_lost, hit_frames=hits,
    )

