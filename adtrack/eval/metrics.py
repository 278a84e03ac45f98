"""One-pass evaluation (OPE) metrics: overlap, centre error, precision and success.

Boxes are ``(N, 4)`` arrays of ``(x, y, w, h)`` in pixels, top-left corner plus size, in
any origin as long as prediction and ground truth share it (the differences and
overlaps used here do not depend on it). Ground-truth rows that contain a NaN or a
non-positive width or height mark frames where the target is absent or unannotated;
such frames are **skipped**: they count neither as successes nor as failures and are
left out of the denominators.

Conventions (those of the OTB toolkit, Wu et al. 2015, which the UAV123, UAVDark70 and
ADTrack evaluations inherit, and of pytracking's ``extract_results``):

- Overlap is intersection over union of the two axis-aligned rectangles of continuous
  area ``w * h``. OTB's pixel-inclusive arithmetic (right edge ``x + w - 1``, width
  ``right - left + 1``) gives exactly the same numbers.
- Centre of a box: ``(x + w / 2, y + h / 2)``. OTB writes ``x + (w - 1) / 2``; the
  constant cancels in the difference, so centre errors are identical.
- Success at threshold ``t``: fraction of valid frames with overlap **strictly greater**
  than ``t``, for ``t`` in ``0:0.05:1`` (21 thresholds). Because overlap never exceeds 1,
  the last point is always 0 and a perfect tracker's AUC is ``20 / 21 ≈ 0.952``, as in
  the OTB toolkit.
- Precision at threshold ``t``: fraction of valid frames with centre error **at most**
  ``t`` pixels, for ``t`` in ``0:1:50``. DP (distance precision) is the value at 20 px.
- AUC: mean of the success curve over its 21 thresholds.
- Normalised precision (TrackingNet, Müller et al. 2018, as in pytracking): the centre
  difference divided element-wise by the ground-truth width and height, its Euclidean
  norm compared with ``t`` in ``0:0.01:0.5``; the reported score is the value at 0.2.
- Dataset scores average the per-sequence curves over sequences (each sequence weighs the
  same, regardless of length), then read DP and AUC off the averaged curves.

Predicted boxes containing NaN (a tracker that gave no answer) count as failures on valid
frames: overlap 0 and infinite centre error.

Where this differs from other tools: pytracking's ``uav`` mode divides by all frames and
scores absent-target frames as precision successes and success failures; the toolkit here
skips them, which is what the definitions above state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adtrack.errors import InvalidValue

#: Overlap thresholds of the success plot: ``0:0.05:1`` (21 values).
OVERLAP_THRESHOLDS: np.ndarray = np.round(np.arange(21) * 0.05, 10)
#: Centre-error thresholds of the precision plot, pixels: ``0:1:50`` (51 values).
CENTER_THRESHOLDS: np.ndarray = np.arange(51, dtype=np.float64)
#: Thresholds of the normalised precision plot: ``0:0.01:0.5`` (51 values).
NORM_CENTER_THRESHOLDS: np.ndarray = np.round(np.arange(51) * 0.01, 10)
#: Distance-precision threshold, pixels.
DP_THRESHOLD: float = 20.0
#: Normalised-precision threshold.
NORM_PRECISION_THRESHOLD: float = 0.2

OVERLAP_THRESHOLDS.setflags(write=False)
CENTER_THRESHOLDS.setflags(write=False)
NORM_CENTER_THRESHOLDS.setflags(write=False)


def as_boxes(boxes: np.ndarray | Sequence[Sequence[float]], name: str = "boxes") -> np.ndarray:
    """Return ``boxes`` as a float64 ``(N, 4)`` array, checking its shape.

    Parameters
    ----------
    boxes : array_like, shape (N, 4) or (4,)
        ``(x, y, w, h)`` rows; a single box is promoted to shape ``(1, 4)``.
    name : str
        Name used in error messages.

    Raises
    ------
    ValueError
        If the array is not two-dimensional with four columns.
    """
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 4:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InvalidValue(f"{name} must have shape (N, 4) as (x, y, w, h); got shape {arr.shape}")
    return arr


def _pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred = as_boxes(pred, "pred")
    gt = as_boxes(gt, "gt")
    if pred.shape[0] != gt.shape[0]:
        raise InvalidValue(
            f"pred and gt must have the same number of rows; got {pred.shape[0]} and {gt.shape[0]}"
        )
    return pred, gt


def valid_mask(gt: np.ndarray) -> np.ndarray:
    """Return the frames whose ground truth is usable.

    Parameters
    ----------
    gt : array_like, shape (N, 4)
        Ground-truth ``(x, y, w, h)``.

    Returns
    -------
    ndarray of bool, shape (N,)
        True where all four values are finite and ``w > 0`` and ``h > 0``.
    """
    gt = as_boxes(gt, "gt")
    return np.isfinite(gt).all(axis=1) & (gt[:, 2] > 0) & (gt[:, 3] > 0)


def iou(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Intersection over union of paired boxes.

    Parameters
    ----------
    pred, gt : array_like, shape (N, 4)
        ``(x, y, w, h)`` boxes in the same origin.

    Returns
    -------
    ndarray of float64, shape (N,)
        Overlap in ``[0, 1]``; NaN where the ground truth is invalid (see
        :func:`valid_mask`); 0 where the prediction has a NaN or no area.
    """
    pred, gt = _pair(pred, gt)
    valid = valid_mask(gt)
    left = np.maximum(pred[:, 0], gt[:, 0])
    top = np.maximum(pred[:, 1], gt[:, 1])
    right = np.minimum(pred[:, 0] + pred[:, 2], gt[:, 0] + gt[:, 2])
    bottom = np.minimum(pred[:, 1] + pred[:, 3], gt[:, 1] + gt[:, 3])
    with np.errstate(invalid="ignore"):
        inter = np.clip(right - left, 0.0, None) * np.clip(bottom - top, 0.0, None)
        area_pred = np.clip(pred[:, 2], 0.0, None) * np.clip(pred[:, 3], 0.0, None)
        union = area_pred + gt[:, 2] * gt[:, 3] - inter
        out = np.where(valid, inter / np.where(valid, union, 1.0), np.nan)
    out[valid & ~np.isfinite(pred).all(axis=1)] = 0.0
    return out


def _center_delta(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return (pred[:, :2] + 0.5 * pred[:, 2:]) - (gt[:, :2] + 0.5 * gt[:, 2:])


def _finish_error(err: np.ndarray, pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    valid = valid_mask(gt)
    err = np.where(valid, err, np.nan)
    err[valid & ~np.isfinite(pred).all(axis=1)] = np.inf
    return err


def center_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean distance between box centres, in pixels.

    Parameters
    ----------
    pred, gt : array_like, shape (N, 4)
        ``(x, y, w, h)`` boxes in the same origin.

    Returns
    -------
    ndarray of float64, shape (N,)
        Distance; NaN where the ground truth is invalid, ``inf`` where the prediction
        has a NaN.
    """
    pred, gt = _pair(pred, gt)
    with np.errstate(invalid="ignore"):
        err = np.hypot(*_center_delta(pred, gt).T)
    return _finish_error(err, pred, gt)


def normalized_center_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Centre distance with each axis divided by the ground-truth size (TrackingNet).

    Parameters
    ----------
    pred, gt : array_like, shape (N, 4)
        ``(x, y, w, h)`` boxes in the same origin.

    Returns
    -------
    ndarray of float64, shape (N,)
        ``|((cx_p - cx_g) / w_g, (cy_p - cy_g) / h_g)|``, dimensionless; NaN where the
        ground truth is invalid, ``inf`` where the prediction has a NaN.
    """
    pred, gt = _pair(pred, gt)
    with np.errstate(invalid="ignore", divide="ignore"):
        delta = _center_delta(pred, gt) / gt[:, 2:]
        err = np.hypot(*delta.T)
    return _finish_error(err, pred, gt)


def success_curve(overlaps: np.ndarray, thresholds: np.ndarray = OVERLAP_THRESHOLDS) -> np.ndarray:
    """Fraction of frames whose overlap exceeds each threshold.

    Parameters
    ----------
    overlaps : array_like, shape (N,)
        Per-frame overlaps; NaN entries (invalid ground truth) are skipped.
    thresholds : array_like, shape (T,)
        Overlap thresholds; default ``0:0.05:1``.

    Returns
    -------
    ndarray of float64, shape (T,)
        ``mean(overlap > t)`` over the non-NaN frames, for each ``t``.

    Raises
    ------
    ValueError
        If no frame has a usable overlap.
    """
    return _rate(np.asarray(overlaps, dtype=np.float64), thresholds, above=True)


def precision_curve(errors: np.ndarray, thresholds: np.ndarray = CENTER_THRESHOLDS) -> np.ndarray:
    """Fraction of frames whose centre error is at most each threshold.

    Parameters
    ----------
    errors : array_like, shape (N,)
        Per-frame centre errors (pixels, or normalised units); NaN entries are skipped.
    thresholds : array_like, shape (T,)
        Error thresholds; default ``0:1:50`` pixels.

    Returns
    -------
    ndarray of float64, shape (T,)
        ``mean(error <= t)`` over the non-NaN frames, for each ``t``.

    Raises
    ------
    ValueError
        If no frame has a usable error.
    """
    return _rate(np.asarray(errors, dtype=np.float64), thresholds, above=False)


def _rate(values: np.ndarray, thresholds: np.ndarray, *, above: bool) -> np.ndarray:
    if values.ndim != 1:
        raise InvalidValue(f"per-frame values must be one-dimensional; got shape {values.shape}")
    values = values[~np.isnan(values)]
    if values.size == 0:
        raise InvalidValue("no frame with valid ground truth: the curve is undefined")
    thr = np.asarray(thresholds, dtype=np.float64)[None, :]
    hits = values[:, None] > thr if above else values[:, None] <= thr
    return hits.mean(axis=0)


def curve_value(curve: np.ndarray, thresholds: np.ndarray, at: float) -> float:
    """Return the value of a curve at one of its thresholds.

    Raises
    ------
    ValueError
        If ``at`` is not one of ``thresholds``.
    """
    idx = np.flatnonzero(np.isclose(thresholds, at, rtol=0.0, atol=1e-9))
    if idx.size == 0:
        raise InvalidValue(f"threshold {at} is not among the curve's thresholds")
    return float(curve[idx[0]])


@dataclass(frozen=True)
class Scores:
    """OPE scores of one sequence, or averaged over a set of sequences.

    Attributes
    ----------
    success : ndarray, shape (21,)
        Success curve at :data:`OVERLAP_THRESHOLDS`.
    precision : ndarray, shape (51,)
        Precision curve at :data:`CENTER_THRESHOLDS` (pixels).
    norm_precision : ndarray, shape (51,)
        Normalised precision curve at :data:`NORM_CENTER_THRESHOLDS`.
    frames : int
        Frames scored (valid ground truth), summed over sequences.
    sequences : int
        Number of sequences averaged (1 for a single sequence).
    """

    success: np.ndarray
    precision: np.ndarray
    norm_precision: np.ndarray
    frames: int
    sequences: int = 1

    @property
    def auc(self) -> float:
        """Area under the success curve: its mean over the 21 thresholds."""
        return float(np.mean(self.success))

    @property
    def dp(self) -> float:
        """Distance precision at :data:`DP_THRESHOLD` (20 px)."""
        return curve_value(self.precision, CENTER_THRESHOLDS, DP_THRESHOLD)

    @property
    def norm_dp(self) -> float:
        """Normalised precision at :data:`NORM_PRECISION_THRESHOLD` (0.2)."""
        return curve_value(self.norm_precision, NORM_CENTER_THRESHOLDS, NORM_PRECISION_THRESHOLD)


def score_sequence(pred: np.ndarray, gt: np.ndarray) -> Scores:
    """Score one tracked sequence.

    Parameters
    ----------
    pred, gt : array_like, shape (N, 4)
        Predicted and ground-truth ``(x, y, w, h)`` boxes, frame by frame, same origin.

    Returns
    -------
    Scores
        Curves over the frames with valid ground truth.

    Raises
    ------
    ValueError
        If the shapes differ or no frame has valid ground truth.
    """
    pred, gt = _pair(pred, gt)
    return Scores(
        success=success_curve(iou(pred, gt)),
        precision=precision_curve(center_error(pred, gt)),
        norm_precision=precision_curve(normalized_center_error(pred, gt), NORM_CENTER_THRESHOLDS),
        frames=int(valid_mask(gt).sum()),
    )


def average_scores(scores: Sequence[Scores]) -> Scores:
    """Average scores over sequences, each sequence weighing the same.

    An element that is itself an average of ``k`` sequences weighs ``k``.

    Raises
    ------
    ValueError
        If ``scores`` is empty.
    """
    if len(scores) == 0:
        raise InvalidValue("cannot average the scores of zero sequences")
    weights = [s.sequences for s in scores]
    return Scores(
        success=np.average([s.success for s in scores], axis=0, weights=weights),
        precision=np.average([s.precision for s in scores], axis=0, weights=weights),
        norm_precision=np.average([s.norm_precision for s in scores], axis=0, weights=weights),
        frames=int(sum(s.frames for s in scores)),
        sequences=int(sum(s.sequences for s in scores)),
    )
