"""Translation features of ADTrack: grayscale, fHOG and Colour Names per 4 x 4 cell (SPEC 3).

The feature map of an image patch concatenates, per cell of ``cell_size`` pixels,

==========  ========  ==============================================================
channels    count     feature
==========  ========  ==============================================================
0           1         gray: ``rgb2gray(single(I) / 255) - 0.5``, cell mean
1 .. 31     31        fHOG (:func:`adtrack.fhog.fhog`, 9 orientations, clip 0.2)
32 .. 41    10        Colour Names (:func:`adtrack.colornames.colour_names`), colour only
==========  ========  ==============================================================

so a colour patch gives 42 channels and a one-channel patch 32, as in the official code
(``get_features``), where the colour features are used iff the patch has 3 channels.
Whether a sequence is colour is decided once, on its first frame
(:func:`is_colour_frame`, the official ``init_features`` test); the frames of a grayscale
sequence stored as RGB are reduced to their first channel before feature extraction.

Cell means follow the official ``average_feature_region``: a single-precision integral
image ``cumsum(cumsum(I, 1), 2)`` (zero-padded on top and left) and 4-term box sums
``((S[i1, j1] - S[i1, j0]) - S[i0, j1]) + S[i0, j0]`` divided by ``cell_size**2``. Done in
the same float32 order (:func:`adtrack.cells.cell_means`, re-exported here), the gray and
Colour Names channels are bit-exact with the MATLAB/Octave code; exact means would differ
by up to about 3e-5.

Shapes are (rows, cols, channels); cell ``(i, j)`` covers pixel rows
``i * cell_size .. (i + 1) * cell_size - 1`` (0-based) and likewise for columns; trailing
rows/columns that do not fill a cell are ignored.
"""

from __future__ import annotations

import os

import numba
import numpy as np
import scipy.fft

from adtrack.cells import cell_means, check_cell_size, emit_cell_row, pool_cells
from adtrack.colornames import N_BINS, N_CN_CHANNELS, resolve_cn_table
from adtrack.errors import InvalidType, InvalidValue
from adtrack.fhog import fhog, fhog_num_channels
from adtrack.frames import validate_frame

__all__ = [
    "GRAY_COEFFICIENTS",
    "FeatureExtractor",
    "cell_means",
    "gray_feature",
    "is_colour_frame",
    "windowed_spectra",
]

GRAY_COEFFICIENTS = (0.298936021293775, 0.587043074451121, 0.114020904255103)
"""MATLAB ``rgb2gray`` weights of R, G, B (ITU-R BT.601 luma, as MATLAB rounds them)."""

_SCALE = np.float32(255)
_HALF = np.float32(0.5)


#: ``single(v) / 255`` of every uint8 value ``v`` times each luma weight, in float64:
#: the terms of the official gray value, looked up instead of computed per pixel.
_LUMA_TERMS = np.stack(
    [(np.arange(256, dtype=np.float32) / _SCALE).astype(np.float64) * c for c in GRAY_COEFFICIENTS]
)


@numba.njit(cache=True, nogil=True)
def _pool_colour(
    image: np.ndarray, pixel_table: np.ndarray, with_gray: bool, cell: int, luma: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """:func:`pool_cells` of the per-pixel gray and colour-names planes of an RGB patch.

    ``image`` is ``(H, W, 3)`` uint8; plane ``d`` of a pixel is
    ``pixel_table[cn_index(pixel), d]`` (``pixel_table`` ``(32768, D)`` float32), except
    plane 0 which, ``with_gray``, is the :func:`_gray_pixels` value (luma of
    ``single(I) / 255`` summed in float64, rounded to float32, minus 0.5 in float32), as
    the official code computes them; ``luma`` is :data:`_LUMA_TERMS`, the ``(3, 256)``
    terms of that sum.  Each pixel row's planes are added straight into the running
    column sums.  Returns ``(H // cell, W // cell, D)`` float32.
    """
    depth = pixel_table.shape[1]
    rows, cols = image.shape[0] // cell, image.shape[1] // cell
    width = cols * cell
    first = 1 if with_gray else 0
    down = np.zeros(width * depth, np.float32)
    corners = np.zeros((2, cols + 1, depth), np.float32)
    out = np.empty((rows, cols, depth), np.float32)
    for i in range(rows):
        for r in range(i * cell, (i + 1) * cell):
            for x in range(width):
                red, green, blue = image[r, x, 0], image[r, x, 1], image[r, x, 2]
                row = pixel_table[(red >> 3) + ((green >> 3) << 5) + ((blue >> 3) << 10)]
                at = x * depth
                for d in range(first, depth):
                    down[at + d] += row[d]
                if with_gray:
                    gray = (luma[0, red] + luma[1, green]) + luma[2, blue]
                    down[at] += np.float32(gray) - _HALF
        emit_cell_row(down, cell, corners, i, out)
    return out


def _gray_pixels(image: np.ndarray) -> np.ndarray:
    """Per-pixel ``rgb2gray(single(I) / 255) - 0.5`` (colour) or ``single(I) / 255 - 0.5``."""
    unit = image.astype(np.float32)
    unit /= _SCALE  # single(I) / 255, rounded in single as in MATLAB
    if image.ndim == 2:
        unit -= _HALF
        return unit
    channels = unit.astype(np.float64)
    luma = channels[:, :, 0] * GRAY_COEFFICIENTS[0]
    luma += channels[:, :, 1] * GRAY_COEFFICIENTS[1]
    luma += channels[:, :, 2] * GRAY_COEFFICIENTS[2]
    gray = luma.astype(np.float32)
    gray -= _HALF
    return gray


def gray_feature(image: np.ndarray, cell_size: int = 4) -> np.ndarray:
    """Grayscale feature: ``rgb2gray(single(I) / 255) - 0.5`` averaged over cells.

    Parameters
    ----------
    image : ndarray, (H, W, 3) RGB or (H, W) gray, uint8
        At least one cell in each direction.
    cell_size : int, default 4
        Cell side in pixels.

    Returns
    -------
    ndarray, (H // cell_size, W // cell_size, 1), float32
        In [-0.5, 0.5]. For RGB the luma ``0.298936021293775 R + 0.587043074451121 G +
        0.114020904255103 B`` of ``single(I) / 255`` is summed in double precision and
        rounded to single (MATLAB ``rgb2gray``), then 0.5 is subtracted in single; a gray
        image gives ``single(I) / 255 - 0.5``. Bit-exact with the official
        ``get_colorspace``.

    Raises
    ------
    TypeError, ValueError
        If ``image`` is not a uint8 (H, W) or (H, W, 3) array of at least one cell.
    """
    cell = check_cell_size(cell_size)
    _check_image(image, min_cells=1, cell_size=cell)
    return cell_means(_gray_pixels(image), cell)[:, :, np.newaxis]


def is_colour_frame(frame: np.ndarray) -> bool:
    """Whether a sequence is treated as colour, decided on its first frame.

    Parameters
    ----------
    frame : ndarray, (H, W) or (H, W, C)
        The first frame of the sequence (RGB when 3 channels).

    Returns
    -------
    bool
        True iff ``frame`` has 3 channels and its R and G channels differ somewhere. This
        is the official ``init_features`` test (only R and G are compared). For a non-colour
        sequence the official code keeps channel 1 (R) of every frame, so the features have
        no Colour Names channels (32 instead of 42).

    Raises
    ------
    TypeError, ValueError
        If ``frame`` is not an ndarray of 2 or 3 dimensions.
    """
    if not isinstance(frame, np.ndarray):
        raise InvalidType(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.ndim not in (2, 3):
        raise InvalidValue(f"frame must be (H, W) or (H, W, C), got shape {frame.shape}")
    return (
        frame.ndim == 3 and frame.shape[2] == 3 and not np.array_equal(frame[..., 0], frame[..., 1])
    )


class FeatureExtractor:
    """Feature maps of image patches, configured once (table resolved at construction).

    Parameters
    ----------
    cell_size : int, default 4
        Cell side in pixels.
    use_gray, use_hog, use_cn : bool, default True
        Grayscale (1 channel), fHOG (``3 * hog_orientations + 4``, 31), Colour Names (10,
        colour patches only). At least one must be on.
    hog_orientations : int, default 9
        fHOG contrast-insensitive orientations.
    cn_table : str, path-like, ndarray or None
        Colour-names table for :func:`adtrack.colornames.resolve_cn_table`: a
        ``(32768, 10)`` array or a ``.npy``/``.mat`` file; ``None`` uses
        ``$ADTRACK_CN_TABLE`` or the project's default table. Ignored without CN.

    Raises
    ------
    TypeError, ValueError
        For a parameter of the wrong type or value, or a table that cannot be resolved.

    Examples
    --------
    >>> extract = FeatureExtractor()                       # doctest: +SKIP
    >>> extract(patch_rgb).shape                           # doctest: +SKIP
    (40, 40, 42)
    >>> extract(patch_gray).shape                          # doctest: +SKIP
    (40, 40, 32)
    """

    def __init__(
        self,
        cell_size: int = 4,
        use_gray: bool = True,
        use_hog: bool = True,
        use_cn: bool = True,
        hog_orientations: int = 9,
        cn_table: str | os.PathLike[str] | np.ndarray | None = None,
    ) -> None:
        self.cell_size = check_cell_size(cell_size)
        for name, flag in (("use_gray", use_gray), ("use_hog", use_hog), ("use_cn", use_cn)):
            if not isinstance(flag, bool):
                raise InvalidType(f"{name} must be a bool, got {flag!r}")
        if not (use_gray or use_hog or use_cn):
            raise InvalidValue("at least one of use_gray, use_hog, use_cn must be True")
        self.use_gray, self.use_hog, self.use_cn = use_gray, use_hog, use_cn
        self.hog_orientations = hog_orientations
        self._hog_channels = fhog_num_channels(hog_orientations) if use_hog else 0
        self._table = resolve_cn_table(cn_table) if use_cn else None
        # Per-pixel planes of a colour patch from one lookup: with gray on, a leading zero
        # column receives the gray values, so gray and CN are pooled in a single pass.
        self._pixel_table = None
        if use_cn:
            self._pixel_table = np.zeros((N_BINS, int(use_gray) + N_CN_CHANNELS), np.float32)
            self._pixel_table[:, int(use_gray) :] = self._table

    @property
    def cn_table(self) -> np.ndarray | None:
        """The resolved ``(32768, 10)`` float32 colour-names table, or None without CN."""
        return self._table

    def n_channels(self, colour: bool) -> int:
        """Channels of the feature map of a colour (3-channel) or gray (1-channel) patch."""
        cn = N_CN_CHANNELS if self.use_cn and colour else 0
        return int(self.use_gray) + self._hog_channels + cn

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Feature map of one patch.

        Parameters
        ----------
        image : ndarray, (H, W, 3) RGB or (H, W) gray, uint8
            At least 2 cells in each direction when fHOG is on, 1 otherwise.

        Returns
        -------
        ndarray, (H // cell_size, W // cell_size, n_channels(image.ndim == 3)), float32
            Channels in the order gray, fHOG, Colour Names (those enabled; CN only for
            RGB input).

        Raises
        ------
        TypeError, ValueError
            If ``image`` is not a uint8 (H, W) or (H, W, 3) array of enough cells.
        """
        cell = self.cell_size
        _check_image(image, min_cells=2 if self.use_hog else 1, cell_size=cell)
        colour = image.ndim == 3
        with_cn = self.use_cn and colour
        rows, cols = image.shape[0] // cell, image.shape[1] // cell
        out = np.empty((rows, cols, self.n_channels(colour)), np.float32)
        if with_cn or self.use_gray:
            if self._pixel_table is not None and with_cn:  # with_cn implies a table
                pooled = _pool_colour(image, self._pixel_table, self.use_gray, cell, _LUMA_TERMS)
            else:
                pooled = pool_cells(_gray_pixels(image)[:, :, np.newaxis], cell)
            if self.use_gray:
                out[:, :, 0] = pooled[:, :, 0]
            if with_cn:
                out[:, :, -N_CN_CHANNELS:] = pooled[:, :, -N_CN_CHANNELS:]
        if self.use_hog:
            first = int(self.use_gray)
            out[:, :, first : first + self._hog_channels] = fhog(image, cell, self.hog_orientations)
        return out


def _check_image(image: np.ndarray, min_cells: int, cell_size: int) -> None:
    """Validate a uint8 (H, W) or (H, W, 3) patch of at least ``min_cells`` cells per side."""
    validate_frame(image)
    if min(image.shape[0], image.shape[1]) < min_cells * cell_size:
        raise InvalidValue(
            f"image of shape {image.shape} is smaller than {min_cells} x {min_cells} cells"
            f" of {cell_size} px"
        )


def windowed_spectra(
    features: np.ndarray, window: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Half spectra of a feature map times the cosine window, and times window and mask.

    Parameters
    ----------
    features : (rows, cols, C) float32
        A feature map (:class:`FeatureExtractor`).
    window : (rows, cols) float32
        The cosine window (:attr:`adtrack.geometry.Geometry.cos_window`).
    mask : (rows, cols) float32, optional
        The target-aware mask on the cell grid (:func:`adtrack.mask.mask_to_cells`).

    Returns
    -------
    xf, xf_m : (C, rows, cols//2+1) complex64
        ``rfft2`` over the grid of ``features * window`` and of ``(features * window) *
        mask`` (None without a mask), channels first, products in float32.  Both planes
        are formed in one compiled pass and transformed by one call.
    """
    planes = _window_planes(np.ascontiguousarray(features), window, mask)
    spectra = scipy.fft.rfft2(planes, workers=1)
    return spectra[0], (spectra[1] if mask is not None else None)


@numba.njit(cache=True, nogil=True)
def _window_planes(
    features: np.ndarray, window: np.ndarray, mask: np.ndarray | None
) -> np.ndarray:  # pragma: no cover - compiled
    """``(k, C, rows, cols)`` float32: ``features * window`` channels first, then ``* mask``.

    ``k`` is 2 with a mask, else 1; the masked plane is the windowed value times the mask
    value, both products rounded to float32 as numpy's.
    """
    rows, cols, channels = features.shape
    out = np.empty((1 if mask is None else 2, channels, rows, cols), np.float32)
    for c in range(channels):  # one plane at a time: contiguous writes
        for i in range(rows):
            for j in range(cols):
                out[0, c, i, j] = features[i, j, c] * window[i, j]
    if mask is not None:
        for c in range(channels):
            for i in range(rows):
                for j in range(cols):
                    out[1, c, i, j] = out[0, c, i, j] * mask[i, j]
    return out
