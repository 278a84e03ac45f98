"""Dual correlation filters trained with ADMM (ADTrack eq. 7-12, SPEC section 4).

Both filters are BACF-style: a full-size Fourier-domain filter ``g`` and its
spatially cropped twin ``h`` (support ``P``, target-sized, centred in the
grid), tied by the multiplier ``l`` and the penalty ``gamma`` that grows
x10 per iteration.  The context filter learns from the features ``x``; the
target-focused filter from the masked features ``x_m``; the mutual
constraint ``coupling/2 * ||h_g - h_o||^2`` enters each h-step.

Arrays are half spectra (``scipy.fft.rfft2`` over the two grid axes) of
shape ``(C, rows, cols//2 + 1)`` complex64: all per-frequency steps of the
algorithm are the same on the half spectrum because every quantity is the
transform of a real signal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from adtrack.config import TrackerConfig
from adtrack.rounding import cmul


@dataclass
class _Admm:
    """State of one filter's ADMM: spectra ``g``, ``h``, multiplier ``l``, penalty, buffers.

    ``x``, ``g``, ``h`` and ``l`` are complex64 spectra in the tracker's layout,
    ``(C, rows, cols//2+1)``, so that the element-wise steps run over each channel's
    contiguous spectrum in one loop; ``work`` holds the h-step's right-hand side grid
    row first, ``(rows, C, cols//2+1)``, so that its row transforms are single matrix
    products; ``sxx`` is
    ``(rows, cols//2+1)`` float32.  All are allocated once per training and updated in
    place.
    """

    x: np.ndarray
    sxx: np.ndarray
    g: np.ndarray
    h: np.ndarray
    l: np.ndarray
    work: np.ndarray
    penalty: float
    regulariser: float

    @classmethod
    def start(cls, x: np.ndarray, penalty: float, regulariser: float) -> _Admm:
        """Zero state for the ``(C, rows, cols//2+1)`` complex64 sample spectrum ``x``."""
        x = np.ascontiguousarray(x)
        g, h, l = np.empty_like(x), np.zeros_like(x), np.zeros_like(x)
        work = np.empty((x.shape[1], x.shape[0], x.shape[2]), x.dtype)
        return cls(x, _energy(x), g, h, l, work, penalty, regulariser)

    def filter(self) -> np.ndarray:
        """The filter ``g``, ``(C, rows, cols//2+1)`` complex64 (the state's own array)."""
        return self.g


class DualFilterTrainer:
    """Trains the context and target-focused filters of one sequence.

    Parameters
    ----------
    grid_hw : (int, int)
        Feature grid (rows, cols) in cells.
    support_hw : (int, int)
        Filter support in cells; the support is centred at ``grid // 2``.
    label_f : (rows, cols//2+1) complex
        Half spectrum of the Gaussian label.
    config : TrackerConfig
        ADMM parameters (iterations, lambda, penalty schedule, coupling, schedule).
    """

    def __init__(
        self,
        grid_hw: tuple[int, int],
        support_hw: tuple[int, int],
        label_f: np.ndarray,
        config: TrackerConfig,
    ) -> None:
        self.grid_hw = grid_hw
        self.cells = grid_hw[0] * grid_hw[1]
        r0 = grid_hw[0] // 2 - support_hw[0] // 2
        c0 = grid_hw[1] // 2 - support_hw[1] // 2
        self.support_cols = slice(c0, c0 + support_hw[1])
        # Row transforms restricted to the support rows, as small DFT matrices:
        # inverse (support rows x all frequencies) and forward (all frequencies x support rows).
        support_rows = np.arange(r0, r0 + support_hw[0])
        phase = 2j * np.pi * np.outer(support_rows, np.arange(grid_hw[0])) / grid_hw[0]
        inverse_rows = np.exp(phase) / grid_hw[0]
        self._inverse_rows = np.vstack([inverse_rows.real, inverse_rows.imag]).astype(np.float32)
        self._forward_rows = _planar(np.exp(-phase.T))
        self._inverse_cols, self._forward_cols = real_dft_matrices(grid_hw[1], self.support_cols)
        self.label_f = label_f.astype(np.complex64)
        self.config = config
        self.coupling = config.coupling if config.target_filter else 0.0

    def train(
        self, xf: np.ndarray, xf_m: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Train from scratch on the model spectra; return ``(g_context, g_target)``.

        ``xf_m`` is ``None`` (and so is the returned target filter) when the
        configuration has no target-focused filter.
        """
        cfg = self.config
        ctx = _Admm.start(xf, cfg.admm_penalty, cfg.admm_lambda)
        n_ctx, n_tgt = cfg.admm_iterations, cfg.admm_iterations_target
        if xf_m is None:
            for i in range(n_ctx):
                self._iterate(ctx, None, ctx.penalty, last=i == n_ctx - 1, h_read_later=False)
            return ctx.filter(), None
        tgt = _Admm.start(xf_m, cfg.admm_penalty, cfg.admm_lambda_target)
        coupled = self.coupling != 0
        if cfg.admm_schedule == "official":
            self._official_schedule(ctx, tgt)
        else:
            for i in range(max(n_ctx, n_tgt)):
                if i < n_ctx:
                    self._iterate(ctx, tgt, ctx.penalty, last=i == n_ctx - 1,
                                  h_read_later=coupled and i < n_tgt)
                if i < n_tgt:
                    self._iterate(tgt, ctx, tgt.penalty, last=i == n_tgt - 1,
                                  h_read_later=coupled and i + 1 < n_ctx)
        return ctx.filter(), tgt.filter()

    def _official_schedule(self, ctx: _Admm, tgt: _Admm) -> None:
        """The reference code's order (``run_training.m``), quirks kept on purpose.

        Its inner counter is never reset, so all target-focused iterations run
        inside the first context iteration, coupled to that moment's context
        ``h``; the remaining context iterations see the final target ``h``.
        The target multiplier is updated with the context penalty, which has
        already grown once by then.
        """
        n_ctx, n_tgt = self.config.admm_iterations, self.config.admm_iterations_target
        coupled = self.coupling != 0
        for i in range(n_ctx):
            self._iterate(ctx, tgt, ctx.penalty, last=i == n_ctx - 1,
                          h_read_later=coupled and i == 0 and n_tgt > 0)
            if i == 0:
                for j in range(n_tgt):
                    self._iterate(tgt, ctx, ctx.penalty, last=j == n_tgt - 1,
                                  h_read_later=coupled and n_ctx > 1)

    def _iterate(
        self,
        f: _Admm,
        other: _Admm | None,
        multiplier_penalty: float,
        last: bool,
        h_read_later: bool,
    ) -> None:
        """One ADMM iteration of filter ``f``: g-step, h-step, multiplier, penalty growth.

        On a filter's ``last`` iteration the multiplier is not needed any more,
        and neither is ``h`` unless the other filter reads it later
        (``h_read_later``); skipping them leaves every result unchanged.
        """
        cfg = self.config
        cells = self.cells
        mu = f.penalty
        # g-step (Sherman-Morrison per frequency), written with a = h - l/mu:
        # g = a + x (y/(T mu) - (S_xx y/(T mu) + sum_c conj(x) a) / (S_xx + T mu)).
        _g_step(f.x, f.sxx, f.h, f.l, self.label_f, -1.0 / mu, 1.0 / (cells * mu),
                cells * mu, f.g)
        f.penalty = min(cfg.admm_penalty_growth * mu, cfg.admm_penalty_max)
        if last and not h_read_later:
            return
        # h-step: cropped inverse transform, coupled to the other filter's h.
        coupling = self.coupling if other is not None else 0.0
        rhs = _h_rhs(f.g, f.l, other.h if other is not None and coupling else f.h, mu,
                     coupling / cells, f.work)
        factor = cells / (mu * cells + coupling + f.regulariser)
        self._project(rhs, factor, out=f.h)
        if last:
            return
        _multiplier_step(f.g, f.h, multiplier_penalty, f.l)

    def _project(self, spectrum: np.ndarray, factor: float, out: np.ndarray) -> None:
        """``out = rfft2(P(factor * irfft2(spectrum)))``: keep the centred support, zero elsewhere.

        ``spectrum`` is ``(rows, C, cols//2+1)`` complex64, grid row first; ``out`` is
        ``(C, rows, cols//2+1)`` complex64.  Only the support is transformed back and
        forth, with small DFT matrices in single precision and real products (faster
        than complex ones here): the inverse row transform multiplies the interleaved
        spectrum by the stacked real and imaginary parts of its matrix,
        ``(2 support x rows) @ (rows x 2 C*freqs)``, whose four partial products make
        the real and imaginary planes (:func:`_combine_parts`); the column transforms
        multiply each plane (:func:`real_dft_matrices`); the forward row transform is
        ``(2 rows x 2 support) @ (2 support x C*freqs)`` on the planes (:func:`_planar`).
        Equal to the FFT route up to float32 round-off.
        """
        n_rows, channels, freqs = spectrum.shape
        parts = self._inverse_rows @ spectrum.reshape(n_rows, -1).view(np.float32)
        rows = _combine_parts(parts)
        planes = np.matmul(rows.reshape(2, -1, freqs), self._inverse_cols)
        spatial = planes[0]
        spatial += planes[1]
        spatial *= np.float32(factor)
        half = np.matmul(spatial, self._forward_cols)
        full = self._forward_rows @ half.reshape(-1, channels * freqs)
        _interleave(full.reshape(2, n_rows, channels, freqs), out)


def _planar(matrix: np.ndarray) -> np.ndarray:
    """The real ``(2m, 2n)`` float32 form ``[[re, -im], [im, re]]`` of a complex ``(m, n)`` matrix.

    It multiplies a complex matrix stored as its real plane stacked on its imaginary
    plane, ``(2n, k)``, into the product's planes, ``(2m, k)``.
    """
    re, im = matrix.real, matrix.imag
    return np.block([[re, -im], [im, re]]).astype(np.float32)


def real_dft_matrices(n: int, support: slice) -> tuple[np.ndarray, np.ndarray]:
    """Real DFT matrices between a half spectrum of length ``n // 2 + 1`` and ``support``.

    A half spectrum is held as its real and imaginary planes.  Returns ``(inverse,
    forward)``, float32 ``(2, F, S)`` and ``(2, S, F)`` with ``F = n // 2 + 1`` and ``S``
    the support's length: ``re @ inverse[0] + im @ inverse[1]`` is ``irfft(re + i im, n)``
    at the support's samples (the zero and, for even ``n``, Nyquist terms once, their
    imaginary parts ignored, the others twice), and ``samples @ forward[0]``,
    ``samples @ forward[1]`` are the real and imaginary parts of ``rfft`` of the
    length-``n`` signal holding ``samples`` on the support and zeros elsewhere.
    """
    k = np.arange(n // 2 + 1)
    angle = 2 * np.pi * np.outer(k, np.arange(support.start, support.stop)) / n
    weight = np.where((k == 0) | (2 * k == n), 1.0, 2.0)[:, None] / n
    inverse = np.stack([weight * np.cos(angle), -weight * np.sin(angle)])
    forward = np.stack([np.cos(angle).T, -np.sin(angle).T])
    return inverse.astype(np.float32), forward.astype(np.float32)


# ------------------------------------------------------------------- compiled steps
#
# The element-wise steps fused into single passes over the complex64 spectra, in
# numpy's float32 arithmetic: a complex product rounds as numpy's SIMD loop does
# (:func:`adtrack.rounding.cmul`), a division by a real ``d`` multiplies by ``1 / d``
# (numpy's complex division by ``d + 0j``), sums over channels run in channel order.


@numba.njit(cache=True, nogil=True)
def _energy(x: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``S_xx = sum_c |x_c|^2``, ``(rows, freqs)`` float32, of a C-contiguous (C, rows, freqs) x."""
    channels, rows, freqs = x.shape
    n = rows * freqs
    planes = x.reshape(channels, n).view(np.float32)
    sxx = np.zeros((rows, freqs), np.float32)
    flat = sxx.reshape(n)
    for c in range(channels):
        plane = planes[c]
        for k in range(n):
            re, im = plane[2 * k], plane[2 * k + 1]
            flat[k] += re * re + im * im
    return sxx


@numba.njit(cache=True, nogil=True)
def _g_step(
    x: np.ndarray, sxx: np.ndarray, h: np.ndarray, l: np.ndarray, label: np.ndarray,
    neg_inv_mu: float, label_scale: float, t_mu: float, g: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """g-step of one filter, written into ``g``; C-contiguous (C, rows, freqs) complex64 spectra.

    ``a = h + l * (-1/mu)``; ``s = sum_c conj(x) a``; ``y = label / (T mu)``;
    ``coef = y - (S_xx y + s) / (S_xx + T mu)``; ``g = a + x coef``.  ``sxx`` and
    ``label`` are C-contiguous (rows, freqs) float32 / complex64; ``t_mu = T mu``.  Each
    pass runs over a channel's whole spectrum, its interleaved float32 parts, in one loop.
    """
    channels, rows, freqs = x.shape
    n = rows * freqs
    xs, hs = x.reshape(channels, n).view(np.float32), h.reshape(channels, n).view(np.float32)
    ls, gs = l.reshape(channels, n).view(np.float32), g.reshape(channels, n).view(np.float32)
    energy, y = sxx.reshape(n), label.reshape(n).view(np.float32)
    m = np.float32(neg_inv_mu)
    ys = np.float32(label_scale)
    tm = np.float32(t_mu)
    s = np.zeros(2 * n, np.float32)
    for c in range(channels):
        xc, hc, lc, gc = xs[c], hs[c], ls[c], gs[c]
        for k in range(n):
            re, im = 2 * k, 2 * k + 1
            a_re = np.float32(lc[re] * m) + hc[re]
            a_im = np.float32(lc[im] * m) + hc[im]
            gc[re], gc[im] = a_re, a_im
            p_re, p_im = cmul(xc[re], -xc[im], a_re, a_im)
            s[re] += p_re
            s[im] += p_im
    for k in range(n):  # s becomes coef
        re, im = 2 * k, 2 * k + 1
        d = energy[k]
        y_re = np.float32(y[re] * ys)
        y_im = np.float32(y[im] * ys)
        scl = np.float32(1.0) / np.float32(d + tm)
        s[re] = y_re - np.float32((np.float32(d * y_re) + s[re]) * scl)
        s[im] = y_im - np.float32((np.float32(d * y_im) + s[im]) * scl)
    for c in range(channels):
        xc, gc = xs[c], gs[c]
        for k in range(n):
            re, im = 2 * k, 2 * k + 1
            p_re, p_im = cmul(xc[re], xc[im], s[re], s[im])
            gc[re] += p_re
            gc[im] += p_im


@numba.njit(cache=True, nogil=True)
def _h_rhs(
    g: np.ndarray, l: np.ndarray, other_h: np.ndarray, mu: float, coupling_per_cell: float,
    out: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """Right-hand side of the h-step, ``g mu + l + (coupling / T) h_other``, into ``out``.

    ``g``, ``l``, ``other_h`` are C-contiguous (C, rows, freqs) complex64; ``out`` is
    (rows, C, freqs), grid row first, for the row transforms of the projection.  The
    last term is skipped when ``coupling_per_cell == 0``.  Returns ``out``.
    """
    channels, rows, freqs = g.shape
    m = np.float32(mu)
    w = np.float32(coupling_per_cell)
    gs, ls = g.view(np.float32), l.view(np.float32)
    os_, rhs = other_h.view(np.float32), out.view(np.float32)
    for c in range(channels):
        for r in range(rows):
            gr, lr, orow, dest = gs[c, r], ls[c, r], os_[c, r], rhs[r, c]
            if coupling_per_cell == 0.0:
                for i in range(2 * freqs):
                    dest[i] = np.float32(gr[i] * m) + lr[i]
            else:
                for i in range(2 * freqs):
                    dest[i] = (np.float32(gr[i] * m) + lr[i]) + np.float32(orow[i] * w)
    return out


@numba.njit(cache=True, nogil=True)
def _combine_parts(parts: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Real and imaginary planes ``(2, m, n)`` float32 of a product ``A X`` from its parts.

    ``parts`` is ``(2m, 2n)`` float32: ``[re(A); im(A)] @ X`` with ``X`` interleaved
    ``(re, im)`` along its ``n`` complex columns, so ``re(AX) = re(A) re(X) - im(A) im(X)``
    and ``im(AX) = re(A) im(X) + im(A) re(X)`` are differences and sums of its entries.
    """
    m, n = parts.shape[0] // 2, parts.shape[1] // 2
    planes = np.empty((2, m, n), np.float32)
    for s in range(m):
        real, imag = parts[s], parts[m + s]
        for k in range(n):
            planes[0, s, k] = real[2 * k] - imag[2 * k + 1]
            planes[1, s, k] = real[2 * k + 1] + imag[2 * k]
    return planes


@numba.njit(cache=True, nogil=True)
def _interleave(planes: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[c, r, k] = planes[0, r, c, k] + i planes[1, r, c, k]``: (C, rows, freqs) complex64."""
    channels, rows, freqs = out.shape
    values = out.view(np.float32)
    for c in range(channels):
        for r in range(rows):
            real, imag, dest = planes[0, r, c], planes[1, r, c], values[c, r]
            for k in range(freqs):
                dest[2 * k] = real[k]
                dest[2 * k + 1] = imag[k]


@numba.njit(cache=True, nogil=True)
def _multiplier_step(
    g: np.ndarray, h: np.ndarray, penalty: float, l: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Multiplier update ``l += penalty * (g - h)`` in place, all (rows, C, freqs) complex64."""
    p = np.float32(penalty)
    flat_g, flat_h, flat_l = g.ravel(), h.ravel(), l.ravel()
    for i in range(flat_l.size):
        d_re = np.float32(flat_g[i].real - flat_h[i].real) * p
        d_im = np.float32(flat_g[i].imag - flat_h[i].imag) * p
        flat_l[i] = complex(flat_l[i].real + d_re, flat_l[i].imag + d_im)


@numba.njit(cache=True, nogil=True)
def blend_spectra(
    model: np.ndarray, sample: np.ndarray, phase: np.ndarray, rate: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Model update ``(1 - rate) model + rate (sample phase)``: a new (C, rows, freqs) complex64.

    ``model`` and ``sample`` are (C, rows, freqs) complex64 spectra, ``phase`` the
    (rows, freqs) complex64 shift moving the sample to the new position; numpy's complex64
    rounding (:func:`adtrack.rounding.cmul`).  Each channel is one flat loop over its
    interleaved real and imaginary parts (long loops the compiler vectorises).
    """
    model, sample = np.ascontiguousarray(model), np.ascontiguousarray(sample)
    phase = np.ascontiguousarray(phase)
    channels = model.shape[0]
    n = phase.size
    w = np.float32(rate)
    keep = np.float32(1.0) - w
    out = np.empty_like(model)
    old = model.reshape(channels, n).view(np.float32)
    new = sample.reshape(channels, n).view(np.float32)
    shift = phase.reshape(n).view(np.float32)
    blended = out.reshape(channels, n).view(np.float32)
    for c in range(channels):
        m, s, b = old[c], new[c], blended[c]
        for k in range(n):
            re, im = 2 * k, 2 * k + 1
            p_re, p_im = cmul(s[re], s[im], shift[re], shift[im])
            b[re] = np.float32(keep * m[re]) + np.float32(w * p_re)
            b[im] = np.float32(keep * m[im]) + np.float32(w * p_im)
    return out
