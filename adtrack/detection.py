"""Fused correlation response and its sub-cell peak (SPEC section 5).

``R = ifft2(sum_c conj(g) z + psi * sum_c conj(g_m) z_m)`` on the cell grid,
unshifted (zero displacement at cell (0, 0)).  The peak is the integer
maximum refined by Newton's method on the response's Fourier series.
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
    """``sum_c conj(g_c) z_c``, ``(rows, freqs)`` complex64, of two (C, rows, freqs) complex64."""
    channels, rows, freqs = g.shape
    total = np.zeros((rows, freqs), np.complex64)
    for c in range(channels):
        for r in range(rows):
            for k in range(freqs):
                re, im = cmul(g[c, r, k].real, -g[c, r, k].imag, z[c, r, k].real,
                               z[c, r, k].imag)
                total[r, k] = complex(total[r, k].real + re, total[r, k].imag + im)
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
    ky, kx = row_freqs, col_freqs
    y, x = y0, x0
    for _ in range(iterations):
        ey = np.exp(1j * ky * y)
        ex = np.exp(1j * kx * x)
        resp_x = spectrum @ ex
        y_resp = ey @ spectrum
        grad_y = -np.imag((ky * ey) @ resp_x)
        grad_x = -np.imag(y_resp @ (kx * ex))
        value = 1j * (ey @ resp_x)
        h_yy = np.real(-((ky**2 * ey) @ resp_x) + value)
        h_xx = np.real(-(y_resp @ (kx**2 * ex)) + value)
        h_xy = np.real(-((ky * ey) @ (spectrum @ (kx * ex))))
        det = h_yy * h_xx - h_xy * h_xy
        y = y - (h_xx * grad_y - h_xy * grad_x) / det
        x = x - (h_yy * grad_x - h_xy * grad_y) / det
    refined = float(np.real(np.exp(1j * ky * y) @ spectrum @ np.exp(1j * kx * x))) / (rows * cols)
    if not np.isfinite(refined) or refined < peak_value:
        y, x, refined = y0, x0, peak_value
    wrap = lambda angle: (np.mod(angle + np.pi, 2 * np.pi) - np.pi) / (2 * np.pi)  # noqa: E731
    return Peak(row=float(wrap(y) * rows), col=float(wrap(x) * cols), value=refined)
