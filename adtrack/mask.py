"""Target-aware mask from the illumination change map (ADTrack section III-B, SPEC section 2).

The enhancer changes the luminance of the target differently from its
surroundings; pixels whose change ``D`` lies within ``k`` standard deviations
of its mean over a central statistics window are taken as target, and only
inside a target-sized box centred in the patch (the BACF cropping region).
"""

from __future__ import annotations

import cv2
import numpy as np

from adtrack.frames import matlab_round


def statistics_window(size: int, fraction: tuple[float, float]) -> slice:
    """0-based slice of the central statistics window along one axis of length ``size``.

    Reference: ``round(0.45 * size) : round(0.55 * size)`` (1-based, inclusive).
    """
    lo = int(matlab_round(fraction[0] * size))
    hi = int(matlab_round(fraction[1] * size))
    return slice(max(lo - 1, 0), hi)


def _centred_window(size: int, extent: float) -> slice:
    """0-based slice ``round(n/2 - e/2) : round(n/2 + e/2)`` (1-based, inclusive), clipped."""
    lo = int(matlab_round(size / 2.0 - extent / 2.0))
    hi = int(matlab_round(size / 2.0 + extent / 2.0))
    return slice(min(max(lo - 1, 0), size - 1), min(max(hi, lo), size))


def target_window(size: int, target: float) -> slice:
    """0-based slice of the target box along one axis: ``round((n-t)/2) : round((n+t)/2)`` 1-based.

    The box holds ``t + 1`` pixels for integer ``t``; it is clipped to the patch.
    """
    lo = int(matlab_round((size - target) / 2.0))
    hi = int(matlab_round((size + target) / 2.0))
    return slice(min(max(lo - 1, 0), size), min(max(hi, 0), size))


def target_aware_mask(
    delta: np.ndarray,
    target_hw: tuple[float, float] | np.ndarray,
    sigmas: float = 1.0,
    centre_fraction: tuple[float, float] = (0.45, 0.55),
    target_ratio: float | None = None,
) -> np.ndarray:
    """Binary target mask of a patch from its illumination change map.

    Parameters
    ----------
    delta : (H, W) float
        Illumination change map from :func:`adtrack.enhancer.enhance`.
    target_hw : (float, float)
        Target height and width in patch pixels (reference: ``round(target_sz / scale)``).
    sigmas : float
        Half-width of the accepted band in standard deviations (code: 1; paper: 3).
    centre_fraction : (float, float)
        Statistics window as fractions of the patch size (ICRA code: 0.45 to 0.55).
    target_ratio : float, optional
        Journal code: the statistics window is instead the centred box
        ``round(n/2 - ratio*t/2) : round(n/2 + ratio*t/2)`` (1-based, inclusive).

    Returns
    -------
    (H, W) float32
        1 where ``mean - sigmas*std < delta < mean + sigmas*std`` inside the target box, else 0.
        The standard deviation uses N-1 normalisation.
    """
    h, w = delta.shape
    if target_ratio is None:
        window = statistics_window(h, centre_fraction), statistics_window(w, centre_fraction)
    else:
        window = (_centred_window(h, target_ratio * target_hw[0]),
                  _centred_window(w, target_ratio * target_hw[1]))
    centre = delta[window]
    mean = centre.mean()
    std = centre.std(ddof=1) if centre.size > 1 else 0.0
    mask = np.zeros((h, w), dtype=np.float32)
    rows, cols = target_window(h, target_hw[0]), target_window(w, target_hw[1])
    inside = delta[rows, cols]  # the band is tested only where it is kept
    mask[rows, cols] = (inside > mean - sigmas * std) & (inside < mean + sigmas * std)
    return mask


def mask_to_cells(mask: np.ndarray, grid_hw: tuple[int, int]) -> np.ndarray:
    """Area-average the pixel mask onto the feature grid: ``(rows, cols)`` float32 in [0, 1]."""
    return cv2.resize(mask, (grid_hw[1], grid_hw[0]), interpolation=cv2.INTER_AREA)
