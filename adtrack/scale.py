"""DSST scale filter (SPEC section 6), with the reference code's sample handling.

A scale sample is a ``(D, S)`` float32 matrix: column ``s`` holds the fHOG of
the target region at scale ``scale_factors[s]`` resampled to the fixed scale
model size, flattened and weighted by the Hann window over scales.  The
filter is a 1-D correlation filter along the scale axis, one per feature row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.fft

from adtrack.admm import real_dft_matrices
from adtrack.config import TrackerConfig
from adtrack.enhancer import enhance
from adtrack.fhog import fhog_batch, fhog_num_channels
from adtrack.frames import centred_indices, crop, resize_auto
from adtrack.geometry import symmetric_hann
from adtrack.rounding import cmul

#: Added to the window before dividing by it when samples are shifted (reference value).
_WINDOW_EPS = np.float32(1e-5)

#: Smallest scale model side, in pixels: fHOG needs at least 2 x 2 cells.  The
#: reference code has no guard (it fails on targets under 8 px); larger targets
#: are unaffected.
_MIN_MODEL_SIDE = 8


@dataclass(frozen=True)
class ScaleSpace:
    """The fixed scale search space of a sequence.

    Attributes
    ----------
    factors : (S,) float64
        Relative scales, ``step ** (S//2 - s)``: index 0 is the largest, ``S//2`` is 1.
    window : (S,) float32
        Hann window over scales (symmetric, ends 0).
    label_f : (S,) complex64
        FFT of the Gaussian scale label (peak at the centre index).
    model_hw : (int, int)
        Size (rows, cols) in pixels every scale sample is resampled to.
    min_factor, max_factor : float
        Clamp for the tracker's scale factor (frame pixels per patch pixel).
    """

    factors: np.ndarray
    window: np.ndarray
    label_f: np.ndarray
    model_hw: tuple[int, int]
    min_factor: float
    max_factor: float

    @property
    def centre(self) -> int:
        """Index of the unit scale."""
        return len(self.factors) // 2


def make_scale_space(
    target_hw: np.ndarray,
    base_target_hw: np.ndarray,
    patch_hw: tuple[int, int],
    image_hw: tuple[int, int],
    config: TrackerConfig,
) -> ScaleSpace:
    """Build the scale space from the initial target (frame pixels) and geometry."""
    n, step = config.num_scales, config.scale_step
    offsets = np.arange(1, n + 1) - np.ceil(n / 2)
    sigma = np.sqrt(n) * config.scale_sigma_factor
    label = np.exp(-0.5 * offsets**2 / sigma**2)
    area = float(np.prod(target_hw))
    max_area = config.scale_model_max_area
    factor = np.sqrt(max_area / area) if area > max_area else 1.0
    if area < config.scale_model_min_area:
        factor = np.sqrt(config.scale_model_min_area / area)
    model = np.maximum(np.floor(np.asarray(target_hw) * factor), _MIN_MODEL_SIDE).astype(int)
    min_factor = step ** np.ceil(np.log(np.max(5.0 / np.asarray(patch_hw))) / np.log(step))
    max_factor = step ** np.floor(
        np.log(np.min(np.asarray(image_hw, dtype=np.float64) / base_target_hw)) / np.log(step)
    )
    return ScaleSpace(
        factors=step ** (np.ceil(n / 2) - np.arange(1, n + 1)),
        window=symmetric_hann(n).astype(np.float32),
        label_f=scipy.fft.fft(label).astype(np.complex64),
        model_hw=(int(model[0]), int(model[1])),
        min_factor=float(min_factor),
        max_factor=float(max(max_factor, min_factor)),
    )


def _features(patches: list[np.ndarray], space: ScaleSpace, cell_size: int) -> np.ndarray:
    """fHOG of resampled patches, one flattened column per patch: ``(D, len(patches))`` float32.

    The patches are resampled straight into one preallocated batch.
    """
    first = patches[0]
    resized = np.empty((len(patches), *space.model_hw, *first.shape[2:]), first.dtype)
    for patch, slot in zip(patches, resized, strict=True):
        resize_auto(patch, space.model_hw, out=slot)
    hog = fhog_batch(resized, cell_size)
    return hog.reshape(len(patches), -1).T


def sample_scales(
    frame: np.ndarray,
    pos: np.ndarray,
    base_target_hw: np.ndarray,
    scale: float,
    space: ScaleSpace,
    enhanced: bool,
    cell_size: int,
    enhancer_delta: float = 0.001,
) -> np.ndarray:
    """Windowed scale sample around ``pos`` (0-based ``(row, col)``): ``(D, S)`` float32.

    One crop of the largest scale is taken (and enhanced once when
    ``enhanced``); every scale's region is cut from its centre (reference
    ``crop_scale_sample``).
    """
    factors = scale * space.factors
    largest = np.floor(base_target_hw * factors.max()).astype(int)
    rows = centred_indices(pos[0], int(largest[0]), frame.shape[0])
    cols = centred_indices(pos[1], int(largest[1]), frame.shape[1])
    if rows.min() == rows.max() or cols.min() == cols.max():
        depth = (space.model_hw[0] // cell_size) * (space.model_hw[1] // cell_size)
        return np.zeros((depth * fhog_num_channels(), len(factors)), dtype=np.float32)
    base = crop(frame, pos, largest)  # frame[rows[:, None], cols[None, :]], a view inside
    if enhanced:
        base = enhance(base, enhancer_delta).image
    centre = (base.shape[0] // 2 - 1, base.shape[1] // 2 - 1)
    sizes = np.floor(base_target_hw[None, :] * factors[:, None]).astype(int)
    patches = [crop(base, centre, size) for size in sizes]
    return _features(patches, space, cell_size) * space.window


def shift_scale_sample(
    frame: np.ndarray,
    pos: np.ndarray,
    base_target_hw: np.ndarray,
    scale: float,
    space: ScaleSpace,
    detected: np.ndarray,
    best: int,
    cell_size: int,
) -> np.ndarray:
    """Training sample for the scale model, reusing the detection sample (reference quirk).

    The detection columns are shifted by ``best - centre`` so that the chosen
    scale becomes the centre, re-weighted from their old to their new window
    value; the columns shifted in at the edge are cut from the raw frame
    (no enhancer) around ``floor(pos)``.  For a shift towards larger scales
    (``best < centre``) those new columns are left without the window, as in
    the reference ``shift_sample_scale``.
    """
    shift = best - space.centre
    if shift == 0:
        return detected
    w = space.window
    n = len(w)
    out = np.empty_like(detected)
    if shift > 0:
        src = np.arange(shift, n)
        out[:, : n - shift] = detected[:, src] / (w[src] + _WINDOW_EPS) * w[: n - shift]
        new = np.arange(n - shift, n)
    else:
        src = np.arange(0, n + shift)
        out[:, -shift:] = detected[:, src] / (w[src] + _WINDOW_EPS) * w[-shift:]
        new = np.arange(0, -shift)
    factors = scale * space.factors[new]
    sizes = np.maximum(np.floor(base_target_hw[None, :] * factors[:, None]), 2).astype(int)
    centre = np.floor(pos)
    patches = [crop(frame, centre, size) for size in sizes]
    columns = _features(patches, space, cell_size)
    out[:, new] = columns * w[new] if shift > 0 else columns
    return out


class ScaleFilter:
    """The DSST filter on the half spectrum over scales (the samples are real).

    :attr:`num` is ``(D, S//2+1)`` complex64 and :attr:`den` ``(S//2+1,)`` float32: the
    non-negative frequencies of the full spectra ``(D, S)`` / ``(S,)`` of the reference,
    whose other half is their conjugate mirror (every quantity is the transform of a real
    signal), so the response ``irfft`` of the half equals the real part of the full
    ``ifft``.  A full spectrum given as :attr:`num` / :attr:`den` is read through its
    first ``S//2+1`` columns.

    The transform of the sample last given to :meth:`best_scale` is kept, and
    :meth:`update` reuses it when handed that same array object (the shifted
    training sample is the detection sample itself when the best scale is the
    centre one); samples must not be modified in place in between.
    """

    def __init__(self, space: ScaleSpace, config: TrackerConfig) -> None:
        self.space = space
        self.regulariser = config.scale_lambda
        self.learning_rate = config.scale_learning_rate
        self.num: np.ndarray | None = None
        self.den: np.ndarray | None = None
        self._scales = len(space.factors)
        self._label_f = space.label_f[: self._scales // 2 + 1]
        # rfft along the scales as one real product: (D, S) @ (S, 2F), interleaved parts.
        forward = real_dft_matrices(self._scales, slice(0, self._scales))[1]
        self._dft = np.stack([forward[0], forward[1]], axis=-1).reshape(self._scales, -1)
        self._detected: tuple[np.ndarray, np.ndarray] | None = None

    def _transform(self, sample: np.ndarray) -> np.ndarray:
        """``rfft`` of ``sample`` (D, S) along the scales, reused for the last detection sample.

        Computed as a float32 product with the DFT matrix (S is small: faster than the
        FFT of each row; equal to it up to float32 round-off).
        """
        if self._detected is not None and self._detected[0] is sample:
            return self._detected[1]
        product = np.ascontiguousarray(sample, dtype=np.float32) @ self._dft
        return product.view(np.complex64)

    def update(self, sample: np.ndarray) -> None:
        """Blend the filter learnt from ``sample`` (D, S) into the model (first call: replace)."""
        sample_f = self._transform(sample)
        self._detected = None
        half = sample_f.shape[1]
        if self.num is None or self.den is None:  # rate 1: the new filter exactly
            self.num, self.den = _learn(
                np.zeros_like(sample_f), np.zeros(half, np.float32), sample_f, self._label_f, 1.0
            )
        else:
            self.num, self.den = _learn(
                self.num[:, :half], self.den[:half], sample_f, self._label_f, self.learning_rate
            )

    def best_scale(self, sample: np.ndarray) -> int:
        """Index of the scale with the largest filter response to ``sample`` (first maximum)."""
        if self.num is None or self.den is None:
            raise RuntimeError("ScaleFilter.best_scale() before the first update()")
        self._detected = None
        sample_f = self._transform(sample)
        self._detected = (sample, sample_f)
        half = sample_f.shape[1]
        total = _correlate_scales(self.num[:, :half], sample_f)
        response = scipy.fft.irfft(total / (self.den[:half] + self.regulariser), n=self._scales)
        return int(np.argmax(response))


@numba.njit(cache=True, nogil=True)
def _learn(
    num: np.ndarray, den: np.ndarray, sample_f: np.ndarray, label: np.ndarray, rate: float
) -> tuple:  # pragma: no cover - compiled
    """New ``((1 - rate) num + rate label conj(x), (1 - rate) den + rate sum_d |x_d|^2)``.

    ``num``, ``sample_f`` (``x``) are (D, F) complex64, ``den`` and ``label`` (F,) float32
    and complex64; float32 arithmetic; new arrays (the model's old ones are kept by
    references elsewhere, :mod:`adtrack.plus`).
    """
    depth, freqs = sample_f.shape
    w = np.float32(rate)
    keep = np.float32(1.0) - w
    new_num = np.empty((depth, freqs), np.complex64)
    energy = np.zeros(freqs, np.float32)
    for d in range(depth):
        for k in range(freqs):
            x = sample_f[d, k]
            re, im = cmul(label[k].real, label[k].imag, x.real, -x.imag)
            old = num[d, k]
            new_num[d, k] = complex(np.float32(keep * old.real) + np.float32(w * re),
                                    np.float32(keep * old.imag) + np.float32(w * im))
            energy[k] += x.real * x.real + x.imag * x.imag
    new_den = np.empty(freqs, np.float32)
    for k in range(freqs):
        new_den[k] = np.float32(keep * den[k]) + np.float32(w * energy[k])
    return new_num, new_den


@numba.njit(cache=True, nogil=True)
def _correlate_scales(num: np.ndarray, sample_f: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``sum_d num_d x_d``, (F,) complex64, of two (D, F) complex64 spectra (float32 sums)."""
    depth, freqs = sample_f.shape
    total_re = np.zeros(freqs, np.float32)
    total_im = np.zeros(freqs, np.float32)
    for d in range(depth):
        for k in range(freqs):
            re, im = cmul(num[d, k].real, num[d, k].imag, sample_f[d, k].real,
                          sample_f[d, k].imag)
            total_re[k] += re
            total_im[k] += im
    total = np.empty(freqs, np.complex64)
    for k in range(freqs):
        total[k] = complex(total_re[k], total_im[k])
    return total
