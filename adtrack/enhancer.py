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
    lw = luminance(image.astype(np.float64) / 255.0)
    return float(np.exp(np.mean(np.log(delta + lw))))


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
    compiled (:func:`_luminance_u8`, :func:`_apply_gain`).
    """
    planes = patch if patch.ndim == 3 else patch[:, :, np.newaxis]
    lw = _luminance_u8(planes)
    lw_max = float(lw.max())
    la = float(np.exp(np.mean(np.log(delta + lw))))
    denominator = np.log(lw_max / la + 1.0)
    log_gain = np.log(lw / la + 1.0)
    image, change = _apply_gain(planes, lw, log_gain, denominator)
    return Enhanced(
        image=image if patch.ndim == 3 else image[:, :, 0], delta=change, log_average=la
    )


@numba.njit(cache=True, nogil=True)
def _luminance_u8(planes: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``Lw`` (H, W) float64 of ``(H, W, C)`` uint8 planes, ``C`` 3 (Rec. 601) or 1, in [0, 1].

    As :func:`luminance` of ``planes * (1 / 255)`` in float64: ``(R w0 + G w1) + B w2``.
    """
    height, width, channels = planes.shape
    w0, w1, w2 = LUMA_WEIGHTS[0], LUMA_WEIGHTS[1], LUMA_WEIGHTS[2]
    unit = 1.0 / 255.0
    lw = np.empty((height, width))
    for y in range(height):
        for x in range(width):
            if channels == 1:
                lw[y, x] = planes[y, x, 0] * unit
            else:
                red, green, blue = (planes[y, x, 0] * unit, planes[y, x, 1] * unit,
                                    planes[y, x, 2] * unit)
                lw[y, x] = (red * w0 + green * w1) + blue * w2
    return lw


@numba.njit(cache=True, nogil=True)
def _apply_gain(
    planes: np.ndarray, lw: np.ndarray, log_gain: np.ndarray, denominator: float
) -> tuple:  # pragma: no cover - compiled
    """Enhanced ``(H, W, C)`` uint8 planes and the change map ``(H, W)`` float64.

    ``gain = log_gain / denominator / Lw`` (0 where ``Lw == 0``) in float64, then in
    float32 ``E = single(I / 255) * single(gain)`` and ``floor(clip(255 E, 0, 255) + 0.5)``;
    the change map is the luminance of ``double(E - single(I / 255))``.
    """
    height, width, channels = planes.shape
    w0, w1, w2 = LUMA_WEIGHTS[0], LUMA_WEIGHTS[1], LUMA_WEIGHTS[2]
    image = np.empty((height, width, channels), np.uint8)
    change = np.empty((height, width))
    for y in range(height):
        for x in range(width):
            level = lw[y, x]
            gain = np.float32(0.0 if level == 0 else log_gain[y, x] / denominator / level)
            if channels == 1:
                change[y, x] = _enhance_value(planes, image, y, x, 0, gain)
            else:
                red = _enhance_value(planes, image, y, x, 0, gain)
                green = _enhance_value(planes, image, y, x, 1, gain)
                blue = _enhance_value(planes, image, y, x, 2, gain)
                change[y, x] = (red * w0 + green * w1) + blue * w2
    return image, change


@numba.njit(cache=True, nogil=True, inline="always")
def _enhance_value(
    planes: np.ndarray, image: np.ndarray, y: int, x: int, c: int, gain: np.float32
) -> float:  # pragma: no cover - compiled
    """Enhance one value: write ``floor(clip(255 E, 0, 255) + 0.5)`` to ``image``, return ``E - I``.

    ``E = single(I / 255) * gain`` in float32; the difference is returned in float64.
    The rounding argument is at least 0.5, so truncation is the floor.
    """
    original = np.float32(planes[y, x, c] * (1.0 / 255.0))
    enhanced = original * gain
    scaled = min(max(enhanced * np.float32(255.0), np.float32(0.0)), np.float32(255.0))
    image[y, x, c] = np.uint8(int(scaled + np.float32(0.5)))
    return np.float64(enhanced - original)
