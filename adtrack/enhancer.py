"""Low-light enhancer: global adaptation of luminance (ADTrack section III-A, SPEC section 2).

The enhancer maps the world luminance ``Lw`` of a patch through the
log-average-normalised curve of Ahn et al. (global adaptation)::

    La = exp(mean(log(delta + Lw)))
    Lg = log(Lw / La + 1) / log(max(Lw) / La + 1)

and scales every colour channel by the gain ``Lg / Lw``.  The change of
luminance it causes, ``D = luminance(enhanced - original)``, drives the
target-aware mask (:mod:`adtrack.mask`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

#: Luminance weights of the reference ``get_illuminance`` (Rec. 601).
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114])

#: The small value added before the logarithm (reference code: 0.001; the paper: "a small value").
LOG_DELTA = 0.001


@dataclass(frozen=True)
class Enhanced:
    """Result of :func:`enhance` on one patch.

    Attributes
    ----------
    image : (H, W, 3) or (H, W) uint8
        Enhanced patch, ``round(255 * gain * I)`` saturated to 0..255.
    delta : (H, W) float64
        Illumination change map ``luminance(gain * I - I)``, intensities in [0, 1] units.
    log_average : float
        Log-average luminance ``La`` of the input patch.
    """

    image: np.ndarray
    delta: np.ndarray
    log_average: float


def luminance(image01: np.ndarray) -> np.ndarray:
    """Rec. 601 luminance of an ``(H, W, 3)`` image (any scale); a 2-D image is its own."""
    if image01.ndim == 2:
        return image01
    r, g, b = LUMA_WEIGHTS.astype(image01.dtype)
    return image01[..., 0] * r + image01[..., 1] * g + image01[..., 2] * b


def log_average_luminance(image: np.ndarray, delta: float = LOG_DELTA) -> float:
    """Log-average luminance ``exp(mean(log(0.001 + Lw)))`` of a uint8 image, ``Lw`` in [0, 1].

    This is also the all-day illumination judge's statistic (journal version):
    a frame with a value below 0.148 counts as dark.
    """
    planes = image if image.ndim == 3 else image[:, :, np.newaxis]
    return float(np.exp(np.mean(np.log(delta + _luminance(planes, _DIVIDED)))))


def enhance(patch: np.ndarray, delta: float = LOG_DELTA) -> Enhanced:
    """Apply the global-adaptation enhancer to a uint8 patch.

    Parameters
    ----------
    patch : (H, W, 3) or (H, W) uint8
        Image patch (RGB or gray).
    delta : float
        Added to the luminance before the logarithm of the log-average.

    Returns
    -------
    Enhanced
        The enhanced uint8 patch, the illumination change map and ``La``.

    Notes
    -----
    Follows the reference arithmetic: luminance and gain in float64, the
    per-channel product in float32, ``im2uint8`` rounding half away from
    zero.  Where ``Lw == 0`` the gain is 0, so an all-black patch stays black
    and no NaN appears; a uniform patch has gain 1.  The logarithms and the
    mean are numpy's (its SIMD ``log``); the per-pixel steps around them are
    compiled (:func:`_luminance`, :func:`_gains`, :func:`_apply_gain`).
    """
    planes = patch if patch.ndim == 3 else patch[:, :, np.newaxis]
    lw = _luminance(planes, _SCALED)
    lw_max = float(lw.max())
    la = float(np.exp(np.mean(np.log(delta + lw))))
    denominator = np.log(lw_max / la + 1.0)
    log_gain = np.log(lw / la + 1.0)
    image, change = _apply_gain(planes, _gains(lw, log_gain, denominator))
    return Enhanced(
        image=image if patch.ndim == 3 else image[:, :, 0], delta=change, log_average=la
    )


#: Every uint8 value on the unit scale, as the two reference formulas compute it:
#: ``double(I) / 255`` (the judge, :func:`log_average_luminance`) and ``I * (1 / 255)``
#: (the enhancer); tables make the per-pixel steps look-ups, with identical values.
_DIVIDED = np.arange(256) / 255.0
_SCALED = np.arange(256) * (1.0 / 255.0)


@numba.njit(cache=True, nogil=True)
def _luminance(planes: np.ndarray, unit: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``Lw`` (H, W) float64 of ``(H, W, C)`` uint8 planes (any strides), ``C`` 3 or 1.

    ``unit[v]`` is the value ``v`` on the unit scale (:data:`_DIVIDED` or
    :data:`_SCALED`); colour: ``(unit[R] w0 + unit[G] w1) + unit[B] w2`` (Rec. 601),
    the products taken from per-channel tables.
    """
    height, width, channels = planes.shape
    lw = np.empty((height, width))
    if channels == 1:
        for y in range(height):
            for x in range(width):
                lw[y, x] = unit[planes[y, x, 0]]
        return lw
    red, green, blue = unit * LUMA_WEIGHTS[0], unit * LUMA_WEIGHTS[1], unit * LUMA_WEIGHTS[2]
    for y in range(height):
        for x in range(width):
            lw[y, x] = (red[planes[y, x, 0]] + green[planes[y, x, 1]]) + blue[planes[y, x, 2]]
    return lw


@numba.njit(cache=True, nogil=True)
def _gains(
    lw: np.ndarray, log_gain: np.ndarray, denominator: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Per-pixel gain ``single(log_gain / denominator / Lw)`` (0 where ``Lw == 0``), float32.

    ``(H, W)``; in float64 before the rounding to single, as the reference.
    """
    height, width = lw.shape
    gains = np.empty((height, width), np.float32)
    for y in range(height):
        for x in range(width):
            level = lw[y, x]
            gains[y, x] = np.float32(0.0 if level == 0 else log_gain[y, x] / denominator / level)
    return gains


@numba.njit(cache=True, nogil=True)
def _apply_gain(planes: np.ndarray, gains: np.ndarray) -> tuple:  # pragma: no cover - compiled
    """Enhanced ``(H, W, C)`` uint8 planes and the change map ``(H, W)`` float64.

    In float32 ``E = single(I / 255) * gain`` and the pixel ``floor(clip(255 E, 0, 255) +
    0.5)`` (the argument is at least 0.5, so truncation is the floor); the change map is
    the luminance of ``double(E - single(I / 255))`` (``C`` 3) or that difference (``C`` 1).
    """
    height, width, channels = planes.shape
    w0, w1, w2 = LUMA_WEIGHTS[0], LUMA_WEIGHTS[1], LUMA_WEIGHTS[2]
    unit = _SCALED.astype(np.float32)
    image = np.empty((height, width, channels), np.uint8)
    change = np.empty((height, width))
    if channels == 1:
        for y in range(height):
            for x in range(width):
                change[y, x] = _enhance_value(planes, image, y, x, 0, gains[y, x], unit)
        return image, change
    for y in range(height):
        for x in range(width):
            gain = gains[y, x]
            red = _enhance_value(planes, image, y, x, 0, gain, unit)
            green = _enhance_value(planes, image, y, x, 1, gain, unit)
            blue = _enhance_value(planes, image, y, x, 2, gain, unit)
            change[y, x] = (red * w0 + green * w1) + blue * w2
    return image, change


@numba.njit(cache=True, nogil=True, inline="always")
def _enhance_value(
    planes: np.ndarray, image: np.ndarray, y: int, x: int, c: int, gain: np.float32,
    unit: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Enhance one value: write ``floor(clip(255 E, 0, 255) + 0.5)`` to ``image``, return ``E - I``.

    ``E = unit[I] * gain`` in float32 (``unit``: :data:`_SCALED` in float32); the
    difference is returned in float64.  The rounding argument is at least 0.5, so
    truncation is the floor.
    """
    original = unit[planes[y, x, c]]
    enhanced = original * gain
    scaled = min(max(enhanced * np.float32(255.0), np.float32(0.0)), np.float32(255.0))
    image[y, x, c] = np.uint8(np.int32(scaled + np.float32(0.5)))
    return np.float64(enhanced - original)
