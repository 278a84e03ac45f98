"""Fused correlation response and its sub-cell peak (SPEC section 5).

``R = ifft2(sum_c conj(g) z + psi * sum_c conj(g_m) z_m)`` on the cell grid,
unshifted (zero displacement at cell (0, 0)).  The peak is the integer
maximum refined by Newton's method on the response's Fourier series; the
peak-to-sidelobe ratio and APCE (:func:`response_quality`) say how sharp it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.fft

from adtrack.errors import InvalidValue
from adtrack.rounding import cmul


@dataclass(frozen=True)
class Peak:
    """Location of the response maximum.

    Attributes
    ----------
    row, col : float
        Displacement in cells, wrapped to ``[-n/2, n/2)``; positive = down/right.
    value : float
        Response at the refined peak (or the integer peak when refinement did not improve it).
    """

    row: float
    col: float
    value: float


def fused_response_spectrum(
    g: np.ndarray,
    z: np.ndarray,
    g_m: np.ndarray | None = None,
    z_m: np.ndarray | None = None,
    weight: float = 0.0,
) -> np.ndarray:
    """Half spectrum of the fused response, ``(rows, cols//2+1)`` complex64.

    ``g``, ``z`` (and ``g_m``, ``z_m``) are ``(C, rows, cols//2+1)`` complex64 half
    spectra; ``sum_c conj(g) z + weight * sum_c conj(g_m) z_m`` in numpy's complex64
    rounding, the channel sums in channel order (:func:`_correlate`, :func:`adtrack.rounding.cmul`).
    """
    spectrum = _correlate(g, z)
    if g_m is not None and weight:
        if z_m is None:
            raise InvalidValue("fused_response_spectrum: z_m is required with g_m")
        spectrum += np.float32(weight) * _correlate(g_m, z_m)
    return spectrum


@numba.njit(cache=True, nogil=True)
def _correlate(g: np.ndarray, z: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``sum_c conj(g_c) z_c``, ``(rows, freqs)`` complex64, of two (C, rows, freqs) complex64.

    Each channel is one flat loop over interleaved real and imaginary parts, added to the
    total in channel order.
    """
    g, z = np.ascontiguousarray(g), np.ascontiguousarray(z)
    channels, rows, freqs = g.shape
    n = rows * freqs
    filters = g.reshape(channels, n).view(np.float32)
    samples = z.reshape(channels, n).view(np.float32)
    total = np.zeros((rows, freqs), np.complex64)
    flat = total.reshape(n).view(np.float32)
    for c in range(channels):
        f, s = filters[c], samples[c]
        for k in range(n):
            re, im = 2 * k, 2 * k + 1
            p_re, p_im = cmul(f[re], -f[im], s[re], s[im])
            flat[re] += p_re
            flat[im] += p_im
    return total


def response_map(spectrum_half: np.ndarray, grid_hw: tuple[int, int]) -> np.ndarray:
    """Spatial response ``(rows, cols)`` float32 from its half spectrum (unshifted)."""
    return scipy.fft.irfft2(spectrum_half, s=grid_hw, workers=1)


def newton_peak(
    response: np.ndarray, row_freqs: np.ndarray, col_freqs: np.ndarray, iterations: int
) -> Peak:
    """Integer maximum of ``response`` refined by Newton iterations on its Fourier series.

    Parameters
    ----------
    response : (rows, cols) float
        Unshifted response map.
    row_freqs, col_freqs : float arrays
        Integer DFT frequencies of the grid (:func:`adtrack.geometry.fft_frequencies`).
    iterations : int
        Newton iterations (reference: 5).

    Notes
    -----
    The first maximum in column-major order is taken, as MATLAB's ``max``.
    If the refined value is lower than the integer peak, the integer peak is kept.
    """
    rows, cols = response.shape
    flat = int(np.argmax(response.T))
    col, row = divmod(flat, rows)
    peak_value = float(response[row, col])
    half_r, half_c = (rows - 1) // 2, (cols - 1) // 2
    y0 = 2 * np.pi * (((row + half_r) % rows) - half_r) / rows
    x0 = 2 * np.pi * (((col + half_c) % cols) - half_c) / cols
    spectrum = scipy.fft.fft2(response.astype(np.float64), workers=1)
    y, x, refined = _newton(spectrum, row_freqs, col_freqs, y0, x0, iterations)
    if not np.isfinite(refined) or refined < peak_value:
        y, x, refined = y0, x0, peak_value
    wrap = lambda angle: (np.mod(angle + np.pi, 2 * np.pi) - np.pi) / (2 * np.pi)  # noqa: E731
    return Peak(row=float(wrap(y) * rows), col=float(wrap(x) * cols), value=refined)


@numba.njit(cache=True, nogil=True, error_model="numpy")  # det = 0: inf/NaN, not an exception
def _newton(
    spectrum: np.ndarray, ky: np.ndarray, kx: np.ndarray, y: float, x: float, iterations: int
) -> tuple:  # pragma: no cover - compiled
    """Newton's method on ``R(y, x) = sum_ij S_ij e^(i ky_i y) e^(i kx_j x) / (rows cols)``.

    ``spectrum`` is the ``(rows, cols)`` complex128 DFT of the response; ``y, x`` the
    start (radians of the grid period).  Each step uses the gradient and Hessian of
    the Fourier series (the reference ``resp_newton``), summed in loops rather than
    matrix products (equal up to rounding).  Returns ``(y, x, R(y, x))``.
    """
    rows, cols = spectrum.shape
    ey = np.empty(rows, np.complex128)
    ex = np.empty(cols, np.complex128)
    for _ in range(iterations):
        for i in range(rows):
            ey[i] = np.exp(1j * ky[i] * y)
        for j in range(cols):
            ex[j] = np.exp(1j * kx[j] * x)
        value, grad_y, h_yy, h_xy = 0j, 0j, 0j, 0j
        for i in range(rows):  # rows: S ex and S (kx ex), then weighted by ey
            along, along_k = 0j, 0j
            for j in range(cols):
                term = spectrum[i, j] * ex[j]
                along += term
                along_k += term * kx[j]
            weighted = ey[i] * along
            value += weighted
            grad_y += ky[i] * weighted
            h_yy += ky[i] * ky[i] * weighted
            h_xy += ky[i] * ey[i] * along_k
        grad_x, h_xx = 0j, 0j
        for j in range(cols):  # columns: ey S, weighted by kx ex
            across = 0j
            for i in range(rows):
                across += ey[i] * spectrum[i, j]
            term = across * ex[j] * kx[j]
            grad_x += term
            h_xx += term * kx[j]
        g_y, g_x = -grad_y.imag, -grad_x.imag
        d_yy = (1j * value - h_yy).real
        d_xx = (1j * value - h_xx).real
        d_xy = -h_xy.real
        det = d_yy * d_xx - d_xy * d_xy
        y = y - (d_xx * g_y - d_xy * g_x) / det
        x = x - (d_yy * g_x - d_xy * g_y) / det
    for j in range(cols):
        ex[j] = np.exp(1j * kx[j] * x)
    total = 0j
    for i in range(rows):
        along = 0j
        for j in range(cols):
            along += spectrum[i, j] * ex[j]
        total += np.exp(1j * ky[i] * y) * along
    return y, x, total.real / (rows * cols)


#: Half side (cells) of the window around the peak left out of the sidelobe statistics.
_PEAK_HALF_WINDOW = 5


def response_quality(response: np.ndarray) -> tuple[float, float]:
    """``(psr, apce)`` of an unshifted response map; both 0 for a flat map.

    ``psr = (peak - mean) / std`` over the sidelobe: the response shifted so zero
    displacement is at the centre (``fftshift``), without the 11 x 11 cells around its
    first maximum (the window cut at the map's edges, not wrapped); population std.
    ``apce = (max - min)^2 / mean((R - min)^2)``.  Sums in float64 (one pass each).
    """
    return _quality(np.ascontiguousarray(response), _PEAK_HALF_WINDOW)


@numba.njit(cache=True, nogil=True)
def _quality(response: np.ndarray, half: int) -> tuple:  # pragma: no cover - compiled
    """:func:`response_quality` of a C-contiguous (rows, cols) float map."""
    rows, cols = response.shape
    peak, low = response[0, 0], response[0, 0]
    for i in range(rows):
        for j in range(cols):
            peak = max(peak, response[i, j])
            low = min(low, response[i, j])
    peak, low = np.float64(peak), np.float64(low)
    energy = 0.0
    for i in range(rows):
        for j in range(cols):
            energy += (response[i, j] - low) ** 2
    energy /= rows * cols
    apce = (peak - low) ** 2 / energy if energy > 0 else 0.0
    # The first maximum of the shifted map: shifted[i, j] = response[(i - rows // 2) % rows, ...].
    top, left, best = 0, 0, -np.inf
    for i in range(rows):
        for j in range(cols):
            value = response[(i - rows // 2) % rows, (j - cols // 2) % cols]
            if value > best:
                top, left, best = i, j, value
    r0, r1 = max(top - half, 0), min(top + half + 1, rows)
    c0, c1 = max(left - half, 0), min(left + half + 1, cols)
    count = rows * cols - (r1 - r0) * (c1 - c0)
    if count == 0:
        return 0.0, apce
    total = 0.0
    for i in range(rows):
        for j in range(cols):
            if not (r0 <= i < r1 and c0 <= j < c1):
                total += response[(i - rows // 2) % rows, (j - cols // 2) % cols]
    mean = total / count
    spread = 0.0
    for i in range(rows):
        for j in range(cols):
            if not (r0 <= i < r1 and c0 <= j < c1):
                spread += (response[(i - rows // 2) % rows, (j - cols // 2) % cols] - mean) ** 2
    std = np.sqrt(spread / count)
    return ((peak - mean) / std if std > 0 else 0.0), apce
