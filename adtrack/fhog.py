"""Felzenszwalb HOG (fHOG) as computed by Piotr Dollár's toolbox ``fhog(I, 4, 9)``.

This is the HOG variant of the ADTrack MATLAB code (``fhog(single(im), 4)``, channels 1..31),
which calls the toolbox's ``gradientMex`` (version 3.30) with ``softBin = -1``. Re-implemented
from the algorithm, one image at a time in a numba-compiled kernel (:func:`_fhog_image`):

1. **Gradient.** Per colour channel, central differences ``(I[x+1] - I[x-1]) / 2`` along rows
   and columns, one-sided ``I[1] - I[0]`` and ``I[-1] - I[-2]`` on the first/last row and
   column. At each pixel the channel with the largest squared magnitude wins (the first one
   on ties).
2. **Orientation.** Contrast-sensitive angle ``atan2(gy, gx)`` in ``[0, 2 pi)`` (``gx`` along
   columns, ``gy`` along rows, i.e. image axes with y down). The toolbox gets it from a
   10000-step ``acos`` table indexed by ``trunc(1e4 * gx / |g|)``, plus ``pi`` when ``gy < 0``;
   this table is reproduced. Each pixel votes for the **nearest** of ``2 * n_orients`` bins
   (bin ``k`` centred at ``k * pi / n_orients``): ``softBin = -1`` turns off interpolation
   between orientations.
3. **Spatial binning.** The vote ``|g| / cell_size**2`` is spread bilinearly over the 2 x 2
   nearest cells (cell ``c`` centred at pixel ``c * cell_size + (cell_size - 1) / 2``). Pixels
   beyond ``(H // cell_size) * cell_size`` rows/columns are ignored. Cells on the border get
   the toolbox's ``8/7`` factor per border side (corners ``(8/7)**2``).
4. **Normalisation.** Contrast-insensitive histograms are ``R[k] + R[k + n_orients]``. Their
   squared norms, summed over each 2 x 2 block of cells plus ``eps = 1e-4 / 4 / cell_size**4``,
   give the block factors ``1 / sqrt(.)``, edge-replicated to the border. Each cell uses its 4
   surrounding blocks.
5. **Channels** (``3 * n_orients + 4``, in this order): ``2 * n_orients`` sensitive and
   ``n_orients`` insensitive orientation channels, each ``0.5 * sum_blocks min(R * N, clip)``;
   then 4 texture channels, one per block (the blocks to the lower-right, upper-right,
   lower-left, upper-left of the cell), ``0.2357 * sum_sensitive_bins min(R * N, clip)``.
   The toolbox's all-zero last channel is not returned.

Deviations from the compiled toolbox, both tiny:

* The toolbox computes ``|g|`` and ``gx / |g|`` with SSE approximate ``rsqrt``/``rcp``
  (about 4e-4 relative); here they are exact. On the official ADTrack dumps features agree
  to < 1e-4 absolute except around the rare pixels whose angle lies within ~2e-3 rad of a
  bin boundary (e.g. gradient (13, 7.5), 0.02 deg below 30 deg), which the toolbox may put
  in the neighbouring bin; that changes a few percent of the cells by up to ~0.15. See
  ``tests/test_fhog.py`` for the measured figures.
* A zero gradient casts no vote here; the toolbox casts a ``1e-10`` vote, which yields
  features below ``1e-6`` on flat regions.

References
----------
P. F. Felzenszwalb, R. B. Girshick, D. McAllester, D. Ramanan, "Object Detection with
Discriminatively Trained Part-Based Models", IEEE TPAMI 32(9), 2010, section 6.
P. Dollár, "Piotr's Computer Vision Matlab Toolbox", v3.30, ``channels/fhog.m``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from adtrack.errors import InvalidType, InvalidValue
from adtrack.rounding import fma32

__all__ = ["fhog", "fhog_batch", "fhog_num_channels"]

# Constants of gradientMex v3.30 (single precision, as in the C++ source).
_PI = np.float32(3.14159265)
_ACOS_STEPS = 10000  # acos table resolution: angle = acos(trunc(1e4 * cos) / 1e4)
_ACOS_MARGIN = 10  # table slack for |cos| slightly above 1
_TEXTURE_WEIGHT = np.float32(0.2357)  # ~ 1 / sqrt(18), hard-coded in the toolbox
_BORDER_GAIN = 8.0 / 7.0  # toolbox factor for border cells (exact for cell_size 4)
_TINY = np.float32(1e-10)  # gradientMex clamps 1 / |g| at 1e10
_NEG_KEY = 1 << 15  # orientation-key offset for gy < 0 (table half size > 2 * 10010 + 1)


def fhog_num_channels(n_orients: int = 9) -> int:
    """Number of fHOG channels returned: ``3 * n_orients + 4`` (31 for 9 orientations)."""
    return 3 * _check_int("n_orients", n_orients) + 4


def fhog(
    image: np.ndarray, cell_size: int = 4, n_orients: int = 9, clip: float = 0.2
) -> np.ndarray:
    """Compute fHOG features of one image.

    Parameters
    ----------
    image : ndarray, (H, W) or (H, W, C), uint8 or float32
        Image on the 0..255 scale (rows, cols[, channels]); C >= 1 colour channels, of which
        the strongest gradient is used per pixel. ``H // cell_size`` and ``W // cell_size``
        must both be at least 2.
    cell_size : int, default 4
        Cell side in pixels.
    n_orients : int, default 9
        Number of contrast-insensitive orientations (``2 * n_orients`` sensitive bins).
    clip : float, default 0.2
        Truncation of each normalised histogram value.

    Returns
    -------
    ndarray, (H // cell_size, W // cell_size, 3 * n_orients + 4), float32
        Channels: ``2 * n_orients`` contrast-sensitive, ``n_orients`` contrast-insensitive,
        4 texture. Equal to the toolbox's ``fhog(single(image), cell_size, n_orients,
        clip)(:, :, 1:end-1)`` up to the deviations listed in the module docstring.

    Raises
    ------
    TypeError
        If ``image`` is not an ndarray of dtype uint8 or float32, or a parameter is not a
        number of the right kind.
    ValueError
        If ``image`` has the wrong number of dimensions, no channel, is smaller than 2 x 2
        cells or not finite, or a parameter is out of range.
    """
    _check_array("image", image, (2, 3))
    return _fhog(image[np.newaxis], cell_size, n_orients, clip)[0]


def fhog_batch(
    images: np.ndarray, cell_size: int = 4, n_orients: int = 9, clip: float = 0.2
) -> np.ndarray:
    """Compute fHOG features of a batch of equal-size images at once.

    Parameters
    ----------
    images : ndarray, (N, H, W) or (N, H, W, C), uint8 or float32
        N images on the 0..255 scale, as for :func:`fhog`.
    cell_size, n_orients, clip
        As for :func:`fhog`.

    Returns
    -------
    ndarray, (N, H // cell_size, W // cell_size, 3 * n_orients + 4), float32
        ``result[i] == fhog(images[i], ...)`` (up to float summation order).

    Raises
    ------
    TypeError, ValueError
        As for :func:`fhog`, with ``images`` named.
    """
    _check_array("images", images, (3, 4))
    return _fhog(images, cell_size, n_orients, clip)


def _fhog(images: np.ndarray, cell_size: int, n_orients: int, clip: float) -> np.ndarray:
    """:func:`fhog_batch` on a checked (N, H, W[, C]) array."""
    cell_size = _check_int("cell_size", cell_size)
    n_orients = _check_int("n_orients", n_orients)
    clip32 = _check_clip(clip)
    height, width = images.shape[1], images.shape[2]
    if height // cell_size < 2 or width // cell_size < 2:
        raise InvalidValue(
            f"image size must be at least 2 x 2 cells of {cell_size} px, got {height} x {width}"
        )
    layout = _layout(height, width, cell_size)
    batch = images if images.ndim == 4 else images[..., np.newaxis]
    out = np.empty((images.shape[0], layout.hb, layout.wb, 3 * n_orients + 4), np.float32)
    _fhog_images(
        batch, cell_size, n_orients, clip32, np.float32(1e-4 / 4 / cell_size**4),
        layout.base, layout.weight, layout.blocks, _orientation_table(n_orients), out,
    )
    return out


# --------------------------------------------------------------------------- helpers


@dataclass(frozen=True)
class _Layout:
    """Precomputed bilinear scatter of pixels into cells for one (H, W, cell) image shape.

    Pixels are in row-major (H, W) order. ``base[k, p]`` is the index (row-major) of the
    k-th of the 4 cells pixel ``p`` votes into and ``weight[k, p]`` its bilinear weight
    divided by ``cell_size**2``, times the toolbox's 8/7 factors of border cells (0 for
    cells outside the grid and for ignored pixels).

    ``blocks[c, m]`` is the flat index of the c-th 2 x 2 block (of the ``(hb - 1) x
    (wb - 1)`` block grid) normalising cell ``m``: the blocks whose top-left cell is (y, x),
    (y - 1, x), (y, x - 1), (y - 1, x - 1), i.e. lower-right, upper-right, lower-left,
    upper-left of the cell, clamped to the grid as gradientMex pads its block grid by
    edge replication.
    """

    hb: int
    wb: int
    base: np.ndarray
    weight: np.ndarray
    blocks: np.ndarray


@lru_cache(maxsize=32)
def _layout(height: int, width: int, cell_size: int) -> _Layout:
    hb, wb = height // cell_size, width // cell_size

    def axis_weights(n_pixels: int, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
        # Pixel i sits at cell coordinate (i + 0.5) / s - 0.5; it votes for floor() and
        # floor() + 1 with linear weights. Returns cells (2, n) and weights (2, n).
        pos = (np.arange(n_pixels) + 0.5) / cell_size - 0.5
        lo = np.floor(pos).astype(np.intp)
        frac = pos - lo
        cells = np.stack([lo, lo + 1])
        weights = np.stack([1.0 - frac, frac])
        valid = (cells >= 0) & (cells < n_cells) & (np.arange(n_pixels) < n_cells * cell_size)
        return np.where(valid, cells, 0), np.where(valid, weights, 0.0)

    cy, wy = axis_weights(height, hb)
    cx, wx = axis_weights(width, wb)
    # The 4 (row cell, col cell) combinations (k = 2 * row choice + col choice), each
    # over pixels (y, x).
    cell = (cy[:, None, :, None] * wb + cx[None, :, None, :]).reshape(4, height * width)
    weight = (wy[:, None, :, None] * wx[None, :, None, :]).reshape(4, height * width)
    gain_y = np.ones(hb)
    gain_y[[0, -1]] *= _BORDER_GAIN
    gain_x = np.ones(wb)
    gain_x[[0, -1]] *= _BORDER_GAIN
    weight = weight * (gain_y[:, None] * gain_x[None, :]).ravel()[cell] / cell_size**2
    y, x = np.arange(hb)[:, None], np.arange(wb)[None, :]
    blocks = [
        np.clip(y - dy, 0, hb - 2) * (wb - 1) + np.clip(x - dx, 0, wb - 2)
        for dy, dx in ((0, 0), (1, 0), (0, 1), (1, 1))
    ]
    arrays = (
        cell.astype(np.intp),
        weight.astype(np.float32),
        np.stack(blocks).reshape(4, -1).astype(np.intp),
    )
    for array in arrays:
        array.flags.writeable = False
    return _Layout(hb, wb, *arrays)


@lru_cache(maxsize=8)
def _orientation_table(n_orients: int) -> np.ndarray:
    """Sensitive bin (intp) of every orientation key, see :func:`_orientation_bins`.

    Reproduces gradientMex's ``acosTable`` (``acos(i / 1e4)``, capped at ``pi - 1e-6``), its
    ``+ pi`` for ``gy < 0`` (where the cosine is negated before the lookup) and the
    nearest-bin rounding ``int(angle * n_bins / (2 pi) + 0.5) mod n_bins``, all in float32.
    """
    n, margin = _ACOS_STEPS, _ACOS_MARGIN
    i = np.arange(-n - margin, n + margin + 1)
    cosine = np.clip(i, -n, n).astype(np.float32) / np.float32(n)
    angle = np.arccos(cosine.astype(np.float64)).astype(np.float32)  # correctly rounded
    angle[i >= n] = 0.0
    angle[i < -n] = _PI
    cap = _PI - np.float32(1e-6)
    angle[(i < n // 10) & (angle > cap)] = cap
    table = np.zeros(2 * _NEG_KEY, np.float32)
    table[: i.size] = angle  # gy >= 0: angle of t
    table[_NEG_KEY : _NEG_KEY + i.size] = angle[::-1] + _PI  # gy < 0: angle of -t, plus pi
    n_bins = 2 * n_orients
    scale = np.float32(n_bins) / (np.float32(2.0) * _PI)
    bins = (table * scale + np.float32(0.5)).astype(np.intp)
    bins[bins >= n_bins] = 0
    bins.flags.writeable = False
    return bins


@numba.njit(cache=True, nogil=True)
def _neighbours(n: int) -> tuple:  # pragma: no cover - compiled
    """Per index of an axis of length ``n >= 2``: the two pixels differenced and the scale.

    Returns ``(lo, hi, scale)``: (intp, intp, float32) arrays of length ``n``, the central
    difference ``(I[i + 1] - I[i - 1]) / 2`` inside, ``I[1] - I[0]`` and ``I[-1] - I[-2]``
    at the ends.
    """
    lo = np.arange(n) - 1
    hi = np.arange(n) + 1
    scale = np.full(n, np.float32(0.5))
    lo[0], hi[0], scale[0] = 0, 1, 1.0
    lo[n - 1], hi[n - 1], scale[n - 1] = n - 2, n - 1, 1.0
    return lo, hi, scale


@numba.njit(cache=True, nogil=True)
def _fhog_images(
    images: np.ndarray, cell: int, n_orients: int, clip: np.float32, eps: np.float32,
    base: np.ndarray, weight: np.ndarray, blocks: np.ndarray, table: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`_fhog_image` of each of ``images`` (N, H, W, C) into ``out`` (N, hb, wb, 3n + 4)."""
    for i in range(images.shape[0]):
        _fhog_image(images[i], cell, n_orients, clip, eps, base, weight, blocks, table, out[i])


@numba.njit(cache=True, nogil=True)
def _fhog_image(
    image: np.ndarray, cell: int, n_orients: int, clip: np.float32, eps: np.float32,
    base: np.ndarray, weight: np.ndarray, blocks: np.ndarray, table: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """fHOG of one ``(H, W, C)`` uint8/float32 image into ``out`` ``(hb, wb, 3n + 4)`` float32.

    Steps 1-5 of the module docstring, in float32 as gradientMex: the strongest
    channel's gradient (first on ties), the orientation key
    ``trunc(1e4 gx / max(|g|, 1e-10)) + 10010`` (``+ _NEG_KEY`` for ``gy < 0``) looked up
    in ``table`` (:func:`_orientation_table`), the bilinear votes ``|g| * weight[k, p]``
    of the ``_Layout`` arrays ``base``/``weight``/``blocks`` added cell by cell in
    (k, pixel) order, and the block normalisation with ``eps`` and ``clip``.
    """
    mag, bins = _gradient_bins(image, table)
    hist = _cell_histograms(mag, bins, base, weight, 3 * n_orients, out.shape[0] * out.shape[1])
    _normalise(hist, blocks, n_orients, clip, eps, out)


@numba.njit(cache=True, nogil=True)
def _gradient_bins(image: np.ndarray, table: np.ndarray) -> tuple:  # pragma: no cover - compiled
    """Per-pixel magnitude (float32) and sensitive bin (intp), flat ``(H * W,)`` row-major.

    Per channel in float32, ``gx = (I[y, x + 1] - I[y, x - 1]) / 2`` and likewise ``gy``
    inside, one-sided differences on the first and last column/row; the channel of the
    strictly largest ``gx^2 + gy^2`` wins (the first on ties).  The orientation key is
    ``trunc(1e4 gx / max(|g|, 1e-10)) + 10010``, plus ``_NEG_KEY`` where ``gy < 0``, looked
    up in ``table`` (:func:`_orientation_table`).  Works on planar float32 rows so that
    the inner loops vectorise.
    """
    height, width, channels = image.shape
    planes = np.empty((channels, height, width), np.float32)
    for c in range(channels):  # one plane at a time: contiguous writes (4x faster)
        for y in range(height):
            for x in range(width):
                planes[c, y, x] = image[y, x, c]
    mag = np.empty(height * width, np.float32)
    bins = np.empty(height * width, np.intp)
    y0, y1, sy = _neighbours(height)
    gx, gy = np.empty(width, np.float32), np.empty(width, np.float32)
    best = np.empty(width, np.float32)
    best_gx, best_gy = np.empty(width, np.float32), np.empty(width, np.float32)
    keys = np.empty(width, np.int32)
    half, steps = np.float32(0.5), np.float32(_ACOS_STEPS)
    offset, negative = np.int32(_ACOS_STEPS + _ACOS_MARGIN), np.int32(_NEG_KEY)
    for y in range(height):
        for c in range(channels):
            row, up, down = planes[c, y], planes[c, y0[y]], planes[c, y1[y]]
            gx[0] = row[1] - row[0]
            for x in range(1, width - 1):
                gx[x] = (row[x + 1] - row[x - 1]) * half
            gx[width - 1] = row[width - 1] - row[width - 2]
            for x in range(width):
                gy[x] = (down[x] - up[x]) * sy[y]
                m2 = gx[x] * gx[x] + gy[x] * gy[x]
                larger = c == 0 or m2 > best[x]
                best[x] = m2 if larger else best[x]
                best_gx[x] = gx[x] if larger else best_gx[x]
                best_gy[x] = gy[x] if larger else best_gy[x]
        first = y * width
        for x in range(width):
            magnitude = np.sqrt(best[x])
            mag[first + x] = magnitude
            ratio = np.float32(best_gx[x] * steps) / max(magnitude, _TINY)
            keys[x] = np.int32(ratio) + offset + (negative if best_gy[x] < 0 else 0)
        for x in range(width):
            bins[first + x] = table[keys[x]]
    return mag, bins


@numba.njit(cache=True, nogil=True)
def _cell_histograms(
    mag: np.ndarray, bins: np.ndarray, base: np.ndarray, weight: np.ndarray, n_rows: int,
    n_cells: int,
) -> np.ndarray:  # pragma: no cover - compiled
    """Bilinear cell histograms ``(n_rows, n_cells)`` float32 (sensitive bins in the first rows).

    Votes ``mag[p] * weight[k, p]`` are added in (k, pixel) order, in float32.
    """
    hist = np.zeros((n_rows, n_cells), np.float32)
    for k in range(4):
        for p in range(mag.size):
            hist[bins[p], base[k, p]] += mag[p] * weight[k, p]
    return hist


@numba.njit(cache=True, nogil=True)
def _normalise(
    hist: np.ndarray, blocks: np.ndarray, n_orients: int, clip: np.float32, eps: np.float32,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Block-normalised, clipped channels of ``hist`` ``(3n, hb * wb)`` into ``out``.

    ``out`` is ``(hb, wb, 3n + 4)`` float32; the insensitive rows ``2n..3n`` of ``hist``
    are filled first.
    """
    hb, wb = out.shape[0], out.shape[1]
    n_cells = hb * wb
    n_bins, n_hist = 2 * n_orients, 3 * n_orients
    half = np.float32(0.5)
    energy = np.zeros(n_cells, np.float32)
    for o in range(n_orients):
        for m in range(n_cells):
            v = hist[o, m] + hist[o + n_orients, m]
            hist[n_bins + o, m] = v
            energy[m] += v * v
    norm = np.empty((hb - 1) * (wb - 1), np.float32)
    for by in range(hb - 1):
        for bx in range(wb - 1):
            m = by * wb + bx
            total = ((energy[m] + energy[m + wb]) + energy[m + 1]) + energy[m + wb + 1]
            norm[by * (wb - 1) + bx] = np.float32(1.0) / np.sqrt(total + np.float32(eps))
    limit = np.float32(clip)
    factor = np.empty((4, wb), np.float32)
    clipped = np.empty((4, n_hist, wb), np.float32)
    texture = np.empty(wb, np.float32)
    for row in range(hb):  # a row of cells at a time, the inner loops over its cells
        first = row * wb
        for b in range(4):
            for col in range(wb):
                factor[b, col] = norm[blocks[b, first + col]]
        for b in range(4):
            for o in range(n_hist):
                for col in range(wb):
                    clipped[b, o, col] = min(hist[o, first + col] * factor[b, col], limit)
        for o in range(n_hist):
            for col in range(wb):
                total = ((clipped[0, o, col] + clipped[1, o, col]) + clipped[2, o, col])
                out[row, col, o] = half * (total + clipped[3, o, col])
        for b in range(4):
            texture[:] = 0.0
            for o in range(n_bins):
                for col in range(wb):
                    # Fused multiply-add in bin order, as the BLAS product this replaced.
                    texture[col] = fma32(_TEXTURE_WEIGHT, clipped[b, o, col], texture[col])
            for col in range(wb):
                out[row, col, n_hist + b] = texture[col]


# ------------------------------------------------------------------------ validation


def _check_array(name: str, array: object, ndims: tuple[int, ...]) -> None:
    if not isinstance(array, np.ndarray):
        raise InvalidType(f"{name} must be a numpy ndarray, got {type(array).__name__}")
    if array.dtype not in (np.uint8, np.float32):
        raise InvalidType(f"{name} dtype must be uint8 or float32, got {array.dtype}")
    if array.ndim not in ndims:
        raise InvalidValue(
            f"{name} must have {' or '.join(map(str, ndims))} dimensions, got shape {array.shape}"
        )
    if array.ndim == max(ndims) and array.shape[-1] < 1:
        raise InvalidValue(f"{name} must have at least one channel, got shape {array.shape}")
    if array.dtype == np.float32 and not np.isfinite(array).all():
        raise InvalidValue(f"{name} must be finite (no NaN or inf)")


def _check_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidType(f"{name} must be an int, got {type(value).__name__}")
    if value < 1:
        raise InvalidValue(f"{name} must be >= 1, got {value}")
    return int(value)


def _check_clip(value: object) -> np.float32:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidType(f"clip must be a real number, got {type(value).__name__}")
    if not (np.isfinite(value) and value > 0):
        raise InvalidValue(f"clip must be finite and > 0, got {value}")
    return np.float32(value)
