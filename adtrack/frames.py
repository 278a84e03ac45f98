"""Frame and box validation, MATLAB-compatible rounding, and patch sampling.

Conventions used throughout the package:

* Frames are ``(H, W, 3)`` uint8 RGB or ``(H, W)`` uint8 grayscale.
* Boxes at the public API are ``(x, y, w, h)`` in 0-based float pixels:
  ``(x, y)`` is the top-left corner, the top-left pixel's corner is (0, 0).
* Inside the tracker a position is the target centre ``(row, col)`` in the
  same 0-based pixel units.  The reference implementation works in MATLAB's
  1-based units; every formula here is the 1-based one shifted by one pixel,
  which commutes with its ``floor``/``round`` steps, so results are identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from adtrack.errors import InvalidType, InvalidValue


def matlab_round(x: np.ndarray | float) -> np.ndarray:
    """Round half away from zero, as MATLAB's ``round`` (``np.round`` rounds half to even)."""
    x = np.asarray(x, dtype=np.float64)
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def validate_frame(frame: np.ndarray, expected_shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Check that ``frame`` is a usable image and return it as a contiguous array.

    Parameters
    ----------
    frame : (H, W, 3) or (H, W) uint8 ndarray
        RGB or grayscale image.
    expected_shape : tuple, optional
        The shape every frame of the sequence must have (fixed at ``init``).

    Raises
    ------
    TypeError
        If ``frame`` is not a numpy array of dtype uint8.
    ValueError
        If it is empty, has the wrong number of dimensions or channels, or its
        shape differs from ``expected_shape``.
    """
    if not isinstance(frame, np.ndarray):
        raise InvalidType(f"frame must be a numpy.ndarray, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise InvalidType(f"frame must have dtype uint8 (RGB 0..255), got {frame.dtype}")
    if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] != 3):
        raise InvalidValue(f"frame must have shape (H, W, 3) or (H, W), got {frame.shape}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise InvalidValue(f"frame is empty: shape {frame.shape}")
    if expected_shape is not None and frame.shape != expected_shape:
        raise InvalidValue(
            f"frame shape changed mid-sequence: expected {expected_shape}, got {frame.shape}"
        )
    return np.ascontiguousarray(frame)


def validate_box(box: Sequence[float], frame_shape: tuple[int, ...]) -> np.ndarray:
    """Check an ``(x, y, w, h)`` box (0-based pixels) against a frame and return it as float64.

    Raises
    ------
    ValueError
        If the box does not have 4 finite values, has a non-positive width or
        height, or lies entirely outside the image.
    """
    try:
        b = np.asarray(box, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidType(f"box must be 4 numbers (x, y, w, h), got {box!r}") from exc
    if b.size != 4:
        raise InvalidValue(f"box must have 4 values (x, y, w, h), got {b.size}: {box!r}")
    if not np.all(np.isfinite(b)):
        raise InvalidValue(f"box has non-finite values: {tuple(b)}")
    x, y, w, h = b
    if w <= 0 or h <= 0:
        raise InvalidValue(f"box width and height must be positive, got w={w:g}, h={h:g}")
    height, width = frame_shape[:2]
    if x >= width or y >= height or x + w <= 0 or y + h <= 0:
        raise InvalidValue(
            f"box {tuple(float(v) for v in b)} lies entirely outside the {width}x{height} image"
        )
    return b


def centred_indices(centre: float, size: int, limit: int) -> np.ndarray:
    """0-based indices of a ``size``-long window around ``centre``, clamped to ``[0, limit)``.

    Reproduces the reference ``floor(pos) + (1:sz) - floor(sz/2)`` with
    replicated borders.
    """
    idx = int(np.floor(centre)) + np.arange(1, size + 1) - size // 2
    return np.clip(idx, 0, limit - 1)


def resize_auto(
    patch: np.ndarray, out_hw: tuple[int, int], out: np.ndarray | None = None
) -> np.ndarray:
    """Resize with the reference ``mexResize(..., 'auto')`` rule.

    Bilinear when the new width exceeds the old height, area averaging
    otherwise (the rule read from the shipped binary, not its comment).  With
    ``out`` (a C-contiguous array of the result's shape and dtype) the result is
    written there and ``out`` is returned; otherwise a patch of the size asked
    for is returned as it is.
    """
    out_h, out_w = int(out_hw[0]), int(out_hw[1])
    if patch.shape[0] == out_h and patch.shape[1] == out_w:
        if out is None:
            return patch
        np.copyto(out, patch)
        return out
    interp = cv2.INTER_LINEAR if out_w > patch.shape[0] else cv2.INTER_AREA
    return cv2.resize(patch, (out_w, out_h), dst=out, interpolation=interp)


def crop(
    image: np.ndarray, centre: Sequence[float] | np.ndarray, size_hw: Sequence[int] | np.ndarray
) -> np.ndarray:
    """Crop ``size_hw`` pixels around ``centre = (row, col)`` with replicated borders.

    ``image`` is ``(H, W)`` or ``(H, W, C)``.  A window inside the image is returned as
    a view; otherwise a new array equal to ``image[rows[:, None], cols[None, :]]`` with
    the :func:`centred_indices` of both axes, made by OpenCV's border replication
    (``cv2.copyMakeBorder``; the index gather is about 50 times slower on large windows).
    """
    h, w = int(size_hw[0]), int(size_hw[1])
    top = math.floor(centre[0]) + 1 - h // 2
    left = math.floor(centre[1]) + 1 - w // 2
    if top >= 0 and left >= 0 and top + h <= image.shape[0] and left + w <= image.shape[1]:
        return image[top : top + h, left : left + w]
    if h < 1 or w < 1:  # an empty window (nothing to replicate)
        return np.empty((max(h, 0), max(w, 0), *image.shape[2:]), image.dtype)
    first_row, stop_row, above, below = _replicated_span(top, h, image.shape[0])
    first_col, stop_col, before, after = _replicated_span(left, w, image.shape[1])
    inside = image[first_row:stop_row, first_col:stop_col]
    return cv2.copyMakeBorder(inside, above, below, before, after, cv2.BORDER_REPLICATE)


def _replicated_span(start: int, size: int, limit: int) -> tuple[int, int, int, int]:
    """The pixels ``start .. start + size - 1`` of an axis of ``limit``, clamped to it.

    Returns ``(first, stop, before, after)``: the image's ``first .. stop - 1`` with
    ``before`` copies of its first and ``after`` of its last pixel around them.
    """
    before = min(max(-start, 0), size)
    after = min(max(start + size - limit, 0), size)
    first, stop = start + before, start + size - after
    if first < stop:
        return first, stop, before, after
    if start >= limit:  # the whole window past the end: all the last pixel
        return limit - 1, limit, 0, size - 1
    return 0, 1, size - 1, 0  # the whole window before the start: all the first pixel


def sample_patch(
    image: np.ndarray,
    centre: Sequence[float] | np.ndarray,
    size_hw: Sequence[float] | np.ndarray,
    out_hw: tuple[int, int],
) -> np.ndarray:
    """Crop around ``centre`` and resize to ``out_hw`` (reference ``get_pixels``).

    ``size_hw`` is the crop size in frame pixels; sizes below 1 become 2.
    """
    size = [int(s) if s >= 1 else 2 for s in size_hw]
    return resize_auto(crop(image, centre, size), out_hw)
