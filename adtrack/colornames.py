"""Colour Names features: standard tables, the project's own default table, and lookup.

A colour-names table maps each of the ``32 x 32 x 32 = 32768`` RGB bins of 8 levels per
channel to a 10-dimensional vector. The bin of an 8-bit pixel ``(R, G, B)`` is the 0-based
row ``R // 8 + 32 * (G // 8) + 1024 * (B // 8)`` (the MATLAB code adds 1).

The standard table, ``CNnorm`` (van de Weijer et al. 2009, as shipped with the DSST/ECO
family and the official ADTrack code), is learned from images and is not distributed with
this project; :func:`load_cn_table` reads it from a user-given ``.npy`` or ``.mat`` file.
Without one the project's own table, :func:`default_cn_table`, is used. It is derived
from a small set of stated parameters (the 11 focal colours of the xkcd colour survey and
one lightness range per term), not from images or colour tables (see
:func:`default_cn_table` and ``docs/colornames.md``).

Table resolution (:func:`resolve_cn_table`): an explicit table (array or file), else the
file named by the environment variable ``ADTRACK_CN_TABLE``, else the default table.

Relation between 11 colour-name probabilities and the 10 stored dimensions
--------------------------------------------------------------------------
Colour names assign each bin probabilities ``p`` over the 11 basic colour terms of Berlin
and Kay (:data:`TERMS`, in alphabetical order), which sum to 1. A table of 10 columns
stores ``p @ B`` for an ``(11, 10)`` matrix ``B`` with orthonormal columns orthogonal to the
all-ones vector (:func:`term_basis`), so ``p = t @ B.T + 1/11`` recovers the probabilities
exactly. ``B`` is a hierarchical (Haar-like) contrast basis: column ``k`` contrasts two
groups of terms ``P`` and ``N`` with entries ``+sqrt(|N| / (|P| (|P|+|N|)))`` on ``P`` and
``-sqrt(|P| / (|N| (|P|+|N|)))`` on ``N``. Analysis of ``CNnorm`` shows it is exactly of this
form (recovered probabilities are non-negative to 3e-8 and the rows of one-hot bins
reach the simplex vertices of norm ``sqrt(10/11)``), so the default table uses the same
basis and its channels mean the same contrasts as the standard ones.

References
----------
J. van de Weijer, C. Schmid, J. Verbeek, D. Larlus, "Learning Color Names for Real-World
Applications", IEEE TIP 18(7), 2009.
B. Berlin, P. Kay, "Basic Color Terms: Their Universality and Evolution", 1969.
R. Munroe, "Color Survey Results", xkcd blog, 3 May 2010 (focal colours of the basic
terms: xkcd.com/color/rgb.txt, CC0).
CIE 116-1995, "Industrial Colour-Difference Evaluation" (CIE94 colour difference).
IEC 61966-2-1:1999, sRGB.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from adtrack.cells import cell_means
from adtrack.errors import InvalidType, InvalidValue

__all__ = [
    "CN_TABLE_ENV",
    "N_BINS",
    "N_CN_CHANNELS",
    "TERMS",
    "cn_index",
    "colour_names",
    "default_cn_table",
    "load_cn_table",
    "resolve_cn_table",
    "term_basis",
    "term_probabilities",
]

CN_TABLE_ENV = "ADTRACK_CN_TABLE"
"""Environment variable naming a colour-names table file used when no path is given."""

N_BINS = 32768
"""Rows of a colour-names table: 32 levels per RGB channel."""

N_CN_CHANNELS = 10
"""Columns of a colour-names table (feature channels)."""

TERMS = (
    "black", "blue", "brown", "grey", "green", "orange",
    "pink", "purple", "red", "white", "yellow",
)  # fmt: skip
"""The 11 basic colour terms of Berlin and Kay, in the standard table's order."""

_BIN_WIDTH = 8  # 256 levels / 32 bins
_BINS_PER_CHANNEL = 32

# Focal colour of each term on sRGB displays: the colour named by the bare term in the
# xkcd colour survey (Munroe 2010, about 222 000 sessions; results released under CC0).
_FOCAL_COLOURS = {
    "black": "000000", "blue": "0343df", "brown": "653700", "grey": "929591",
    "green": "15b01a", "orange": "f97306", "pink": "ff81c0", "purple": "7e1e9c",
    "red": "e50000", "white": "ffffff", "yellow": "ffff14",
}  # fmt: skip

# CIELAB lightness range (L* from, to) of each term's prototypes. They encode the
# lightness structure of English naming: brown is dark orange/yellow, pink is light red,
# light yellows stay yellow but dark ones turn olive/brown, blue, green and purple span
# dark (navy, forest, violet) to light (sky, mint, lilac) shades; black, grey and white
# split the neutral axis with gaps at L* 15-30 and 80-95 (boundaries near L* 22.5 and
# 87.5). Project parameters, not fitted to any table.
_LIGHTNESS_RANGES = {
    "black": (0.0, 15.0), "blue": (15.0, 85.0), "brown": (15.0, 50.0),
    "grey": (30.0, 80.0), "green": (20.0, 85.0), "orange": (55.0, 80.0),
    "pink": (55.0, 90.0), "purple": (15.0, 70.0), "red": (25.0, 55.0),
    "white": (95.0, 100.0), "yellow": (80.0, 95.0),
}  # fmt: skip
_ACHROMATIC = frozenset({"black", "grey", "white"})  # prototypes on the neutral axis
_LIGHTNESS_STEP = 5.0  # L* spacing of the lightness variants
_CHUNK = 4096  # bins per block when evaluating the kernels (bounds temporary memory)
_SRGB_TO_XYZ = np.array(
    [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]
)  # IEC 61966-2-1, linear sRGB to CIE XYZ
_D65_WHITE = _SRGB_TO_XYZ.sum(axis=1)  # XYZ of sRGB white (D65 to 4 digits): neutral a*=b*=0


# --------------------------------------------------------------------------- tables


def load_cn_table(path: str | os.PathLike[str]) -> np.ndarray:
    """Load a colour-names table from a ``.npy`` or MATLAB ``.mat`` file.

    Parameters
    ----------
    path : str or path-like
        ``.npy`` holding a ``(32768, 10)`` numeric array, or ``.mat`` (MATLAB v4-v7, read
        with :func:`scipy.io.loadmat`) holding the variable ``CNnorm`` or, failing that,
        exactly one ``32768 x 10`` numeric variable.

    Returns
    -------
    ndarray, (32768, 10), float32, C-contiguous
        Row ``R // 8 + 32 * (G // 8) + 1024 * (B // 8)`` is the vector of that RGB bin.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist or is not a file.
    ValueError
        If the extension is neither ``.npy`` nor ``.mat``, the file cannot be parsed, no
        suitable variable is found, or the array has the wrong shape, a non-numeric dtype or
        non-finite values. Every message names the file.
    """
    return _load_table(Path(path), "")


def _load_table(path: Path, origin: str) -> np.ndarray:
    """:func:`load_cn_table` with ``origin`` (where the path came from) in error messages."""
    where = f"colour-names table {str(path)!r}{origin}"
    if not path.is_file():
        raise FileNotFoundError(f"{where}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise InvalidValue(f"{where}: not a readable .npy array ({err})") from err
    elif suffix == ".mat":
        array = _mat_variable(path, where)
    else:
        raise InvalidValue(f"{where}: unknown extension {path.suffix!r} (expected .npy or .mat)")
    return _checked_table(array, where)


def _mat_variable(path: Path, where: str) -> np.ndarray:
    """The table variable of a ``.mat`` file: ``CNnorm``, else the only 32768 x 10 one."""
    import scipy.io  # deferred: only needed for .mat files

    try:
        variables = scipy.io.loadmat(path)
    except NotImplementedError as err:  # MATLAB v7.3 (HDF5)
        raise InvalidValue(f"{where}: MATLAB v7.3 files are not supported; save with -v7") from err
    except (scipy.io.matlab.MatReadError, OSError, ValueError, TypeError) as err:
        raise InvalidValue(f"{where}: not a readable .mat file ({err})") from err
    if "CNnorm" in variables:
        return variables["CNnorm"]
    names = sorted(k for k in variables if not k.startswith("__"))
    candidates = [
        k for k in names
        if isinstance(variables[k], np.ndarray) and variables[k].shape == (N_BINS, N_CN_CHANNELS)
        and _is_real_numeric(variables[k].dtype)
    ]  # fmt: skip
    if len(candidates) != 1:
        problem = "no" if not candidates else f"{len(candidates)} ({', '.join(candidates)})"
        raise InvalidValue(
            f"{where}: no variable 'CNnorm' and {problem} numeric {N_BINS} x {N_CN_CHANNELS}"
            f" variables; variables present: {names}"
        )
    return variables[candidates[0]]


def _is_real_numeric(dtype: np.dtype) -> bool:
    return np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating)


def _checked_table(array: np.ndarray, where: str) -> np.ndarray:
    """Validate shape, dtype and finiteness; return a float32 C-contiguous copy."""
    if not _is_real_numeric(array.dtype):
        raise InvalidValue(f"{where}: dtype {array.dtype} is not a real numeric type")
    if array.shape != (N_BINS, N_CN_CHANNELS):
        raise InvalidValue(f"{where}: shape {array.shape}, expected ({N_BINS}, {N_CN_CHANNELS})")
    table = np.ascontiguousarray(array, dtype=np.float32)
    if not np.isfinite(table).all():
        bad = int(np.count_nonzero(~np.isfinite(table)))
        raise InvalidValue(f"{where}: {bad} NaN or infinite value(s)")
    return table


def resolve_cn_table(table: str | os.PathLike[str] | np.ndarray | None = None) -> np.ndarray:
    """The colour-names table to use: explicit, else ``$ADTRACK_CN_TABLE``, else the default.

    Parameters
    ----------
    table : str, path-like, ndarray or None
        A table file (see :func:`load_cn_table`) or a ``(32768, 10)`` real array. ``None``
        falls back to the file named by the environment variable :data:`CN_TABLE_ENV`
        (``ADTRACK_CN_TABLE``) when it is set and non-empty, and otherwise to
        :func:`default_cn_table`.

    Returns
    -------
    ndarray, (32768, 10), float32, C-contiguous
        The validated table: a float32 copy for a file or an array of another layout, the
        shared read-only default table otherwise.

    Raises
    ------
    FileNotFoundError, ValueError
        As for :func:`load_cn_table` (for a path from the environment the message says
        so), or an array of the wrong shape, dtype or with non-finite values.
    """
    if isinstance(table, np.ndarray):
        return _checked_table(table, "colour-names table array")
    if table is not None:
        return _load_table(Path(table), "")
    env = os.environ.get(CN_TABLE_ENV, "")
    if env:
        return _load_table(Path(env), f" (from ${CN_TABLE_ENV})")
    return default_cn_table()


@lru_cache(maxsize=1)
def term_basis() -> np.ndarray:
    """Orthonormal basis ``B`` of the zero-sum subspace of the 11 term probabilities.

    Returns
    -------
    ndarray, (11, 10), float64, read-only
        Rows follow :data:`TERMS`; ``B.T @ B = I`` and ``B.sum(axis=0) = 0``, so a table row
        ``t = p @ B`` gives back ``p = t @ B.T + 1/11`` when ``p`` sums to 1.

    Notes
    -----
    Column ``k`` contrasts a group ``P`` of terms (positive) with a group ``N``
    (negative), with entries ``sqrt(|N| / (|P| n))`` on ``P`` and ``-sqrt(|P| / (|N| n))`` on
    ``N``, ``n = |P| + |N|``. The groups (indices into :data:`TERMS`) form a binary tree over
    the alphabetical order, as in the standard ``CNnorm`` table:

    ====  =================================  =======================
    col   P                                  N
    ====  =================================  =======================
    0     black                              blue
    1     brown                              grey
    2     green                              orange
    3     pink                               purple
    4     red                                white
    5     red, white                         yellow
    6     black, blue                        brown, grey
    7     green, orange                      pink, purple
    8     black, blue, brown, grey           green, orange, pink, purple
    9     the first 8 terms                  red, white, yellow
    ====  =================================  =======================
    """
    splits = (
        ((0,), (1,)), ((2,), (3,)), ((4,), (5,)), ((6,), (7,)), ((8,), (9,)),
        ((8, 9), (10,)), ((0, 1), (2, 3)), ((4, 5), (6, 7)),
        ((0, 1, 2, 3), (4, 5, 6, 7)), (tuple(range(8)), (8, 9, 10)),
    )  # fmt: skip
    basis = np.zeros((len(TERMS), N_CN_CHANNELS))
    for col, (pos, neg) in enumerate(splits):
        n_pos, n_neg = len(pos), len(neg)
        basis[list(pos), col] = np.sqrt(n_neg / (n_pos * (n_pos + n_neg)))
        basis[list(neg), col] = -np.sqrt(n_pos / (n_neg * (n_pos + n_neg)))
    basis.setflags(write=False)
    return basis


def _srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB (0..1) of sRGB values on the 0..255 scale (IEC 61966-2-1 decoding)."""
    v = np.asarray(rgb, dtype=np.float64) / 255.0
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _linear_to_lab(linear: np.ndarray) -> np.ndarray:
    """CIELAB (D65 white) of linear sRGB values, ``(..., 3)`` float64."""
    xyz = linear @ _SRGB_TO_XYZ.T / _D65_WHITE
    delta = 6.0 / 29.0
    f = np.where(xyz > delta**3, np.cbrt(xyz), xyz / (3 * delta**2) + 4.0 / 29.0)
    return np.stack(
        [
            116.0 * f[..., 1] - 16.0,
            500.0 * (f[..., 0] - f[..., 1]),
            200.0 * (f[..., 1] - f[..., 2]),
        ],
        axis=-1,
    )


def _luminance(lightness: np.ndarray) -> np.ndarray:
    """Relative luminance Y (white 1) of CIELAB lightness L* (inverse of the L* formula)."""
    f = (lightness + 16.0) / 116.0
    return np.where(f > 6.0 / 29.0, f**3, 3 * (6.0 / 29.0) ** 2 * (f - 4.0 / 29.0))


def _delta_e94_squared(lab: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Squared CIE94 colour difference (graphic arts weights) of ``(n, 3)`` vs ``(m, 3)``.

    ``reference`` supplies the chroma of the weighting functions ``S_C = 1 + 0.045 C``,
    ``S_H = 1 + 0.015 C``; the result is ``(n, m)``.
    """
    d_l = lab[:, None, 0] - reference[None, :, 0]
    chroma = np.hypot(lab[:, 1], lab[:, 2])[:, None]
    ref_chroma = np.hypot(reference[:, 1], reference[:, 2])[None, :]
    d_c = chroma - ref_chroma
    d_ab2 = (lab[:, None, 1] - reference[None, :, 1]) ** 2 + (
        lab[:, None, 2] - reference[None, :, 2]
    ) ** 2
    d_h2 = np.maximum(d_ab2 - d_c**2, 0.0)
    return d_l**2 + (d_c / (1.0 + 0.045 * ref_chroma)) ** 2 + d_h2 / (1.0 + 0.015 * ref_chroma) ** 2


def _focal_linear() -> np.ndarray:
    """Linear sRGB of the 11 focal colours, ``(11, 3)``, rows in :data:`TERMS` order."""
    codes = [_FOCAL_COLOURS[term] for term in TERMS]
    rgb = np.array([[int(code[i : i + 2], 16) for i in (0, 2, 4)] for code in codes])
    return _srgb_to_linear(rgb)


def _prototypes() -> tuple[np.ndarray, np.ndarray]:
    """Prototype colours in CIELAB ``(m, 3)`` and their terms as one-hot rows ``(m, 11)``.

    For each term: its focal colour, plus variants at L* = ``from``, ``from + 5``, ... up
    to ``to`` (:data:`_LIGHTNESS_RANGES`). Variants of black, grey and white are neutral
    (equal linear R, G, B). Those of the other terms, at luminance ``Y`` against the focal
    colour's ``Y_f`` (linear sRGB ``c_f``), are its shades ``(Y / Y_f) c_f`` (the colour
    of the same surface under less light) when darker, and its tints
    ``(1 - u) c_f + u (1, 1, 1)`` with ``u = (Y - Y_f) / (1 - Y_f)`` (additive mixture
    with white) when lighter; both stay inside the sRGB gamut.
    """
    focal = _focal_linear()
    colours, terms = [], []
    for index, (term, c_f) in enumerate(zip(TERMS, focal, strict=True)):
        start, stop = _LIGHTNESS_RANGES[term]
        y = _luminance(np.arange(start, stop + 1e-9, _LIGHTNESS_STEP))[:, None]
        if term in _ACHROMATIC:
            variants = np.repeat(y, 3, axis=1)
        else:
            y_f = float(_SRGB_TO_XYZ[1] @ c_f)
            tint = np.clip((y - y_f) / (1.0 - y_f), 0.0, 1.0)
            variants = np.where(y <= y_f, (y / y_f) * c_f, (1.0 - tint) * c_f + tint)
        colours += [c_f[None, :], variants]
        terms += [index] * (1 + len(variants))
    return _linear_to_lab(np.concatenate(colours)), np.eye(len(TERMS))[terms]


def _bin_centres() -> np.ndarray:
    """sRGB (0..255) of the centre of every bin, ``(32768, 3)`` float64, in table row order."""
    level = np.arange(_BINS_PER_CHANNEL) * _BIN_WIDTH + (_BIN_WIDTH - 1) / 2.0
    row = np.arange(N_BINS)
    return np.stack([level[row % 32], level[(row // 32) % 32], level[row // 1024]], axis=1)


@lru_cache(maxsize=1)
def term_probabilities() -> np.ndarray:
    """Probabilities of the 11 basic colour terms for every RGB bin (the default model).

    Returns
    -------
    ndarray, (32768, 11), float64, read-only
        Row ``R // 8 + 32 * (G // 8) + 1024 * (B // 8)``, columns :data:`TERMS`; rows are
        non-negative and sum to 1.

    Notes
    -----
    A Parzen (Gaussian kernel) classifier over 102 prototype colours ``c_k``, each of one
    term ``t_k``, all of weight 1::

        p(t | x) = sum_{k: t_k = t} exp(-dE94(x, c_k)^2 / (2 s^2)) / (sum over all k)

    * Prototypes (:func:`_prototypes`), built from two documented parameter sets: the 11
      focal colours on sRGB displays from the xkcd colour survey (Munroe 2010), and one
      CIELAB lightness range per term. Each term has its focal colour plus variants every
      5 L* over its range: neutral for black, grey and white, shades (scaled linear RGB)
      or tints (additive mixtures with white) of the focal colour for the others. Equal
      weights make each term a uniform density along its lightness range.
    * ``x``: CIELAB (D65) of the bin centre ``8 i + 3.5`` per channel; ``dE94``: CIE94
      difference (graphic arts weights) with the prototype as reference.
    * ``s``: the median over prototypes of the CIE94 difference to the nearest other
      prototype (5.15), i.e. their spacing; it is computed, not tuned.
    """
    prototypes, membership = _prototypes()
    d2 = _delta_e94_squared(prototypes, prototypes)
    np.fill_diagonal(d2, np.inf)
    sigma2 = np.median(np.sqrt(d2.min(axis=1))) ** 2
    lab = _linear_to_lab(_srgb_to_linear(_bin_centres()))
    probabilities = np.empty((N_BINS, len(TERMS)))
    for start in range(0, N_BINS, _CHUNK):
        d2 = _delta_e94_squared(lab[start : start + _CHUNK], prototypes)
        kernel = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (2.0 * sigma2))
        block = kernel @ membership
        probabilities[start : start + _CHUNK] = block / block.sum(axis=1, keepdims=True)
    probabilities.setflags(write=False)
    return probabilities


@lru_cache(maxsize=1)
def default_cn_table() -> np.ndarray:
    """The project's own colour-names table, derived from stated colour-naming parameters.

    Returns
    -------
    ndarray, (32768, 10), float32, C-contiguous, read-only
        ``term_probabilities() @ term_basis()``: the 11 basic-term probabilities of each
        bin (:func:`term_probabilities`) in the 10-dimensional zero-sum basis of the
        standard table (:func:`term_basis`). Computed once per process (about 0.1 s).

    Notes
    -----
    No image data and no values of the standard ``CNnorm`` table enter the computation;
    only its layout (bins, term order, basis) is shared. Full derivation and a comparison
    with ``CNnorm``: ``docs/colornames.md``.
    """
    table = np.ascontiguousarray(term_probabilities() @ term_basis(), dtype=np.float32)
    table.setflags(write=False)
    return table


# --------------------------------------------------------------------------- lookup


def cn_index(image: np.ndarray) -> np.ndarray:
    """Table row of every pixel: ``R // 8 + 32 * (G // 8) + 1024 * (B // 8)``.

    Parameters
    ----------
    image : ndarray, (H, W, 3), uint8
        RGB image (rows, cols, channels R, G, B).

    Returns
    -------
    ndarray, (H, W), intp
        0-based row indices into a ``(32768, 10)`` table.

    Raises
    ------
    TypeError, ValueError
        If ``image`` is not a uint8 ndarray of shape (H, W, 3).
    """
    _check_rgb(image)
    index = (image[:, :, 2] >> 3).astype(np.intp)
    index <<= 5
    index |= image[:, :, 1] >> 3
    index <<= 5
    index |= image[:, :, 0] >> 3
    return index


def colour_names(image: np.ndarray, table: np.ndarray, cell_size: int = 4) -> np.ndarray:
    """Colour-names feature map: the table vector of every pixel, averaged over cells.

    Parameters
    ----------
    image : ndarray, (H, W, 3), uint8
        RGB image; at least one cell in each direction.
    table : ndarray, (32768, 10)
        Colour-names table (:func:`resolve_cn_table`); float32 C-contiguous is fastest.
    cell_size : int, default 4
        Cell side in pixels; trailing rows/cols beyond whole cells are ignored.

    Returns
    -------
    ndarray, (H // cell_size, W // cell_size, 10), float32
        Cell means computed as the official code does (single-precision integral image,
        see :func:`adtrack.cells.cell_means`); bit-exact with it for the same table.

    Raises
    ------
    TypeError, ValueError
        For an image that is not uint8 (H, W, 3), a table of the wrong shape, or a bad
        ``cell_size``.
    """
    table = np.asarray(table)
    if table.shape != (N_BINS, N_CN_CHANNELS):
        raise InvalidValue(f"table must have shape ({N_BINS}, {N_CN_CHANNELS}), got {table.shape}")
    table = np.ascontiguousarray(table, dtype=np.float32)
    return cell_means(np.take(table, cn_index(image), axis=0), cell_size)


def _check_rgb(image: object) -> None:
    if not isinstance(image, np.ndarray):
        raise InvalidType(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InvalidType(f"image must have dtype uint8, got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidValue(f"image must have shape (H, W, 3), got {image.shape}")
