"""Cell pooling shared by the gray and Colour Names features (SPEC 3).

Cell means follow the official ``average_feature_region``: a single-precision integral
image ``cumsum(cumsum(I, 1), 2)`` (zero-padded on top and left) and 4-term box sums
``((S[i1, j1] - S[i1, j0]) - S[i0, j1]) + S[i0, j0]`` divided by ``cell_size**2``.
:func:`cell_means` is the array entry point; :func:`pool_cells`, :func:`add_row` and
:func:`emit_cell_row` are its compiled building blocks, and :mod:`adtrack.features` uses
:func:`emit_cell_row` in its fused gray + Colour Names pass. Cell ``(i, j)`` covers pixel rows
``i * cell_size .. (i + 1) * cell_size - 1`` (0-based) and likewise for columns.

This module sits below both :mod:`adtrack.features` and :mod:`adtrack.colornames`, which
each import it.
"""

from __future__ import annotations

import numba
import numpy as np

from adtrack.errors import InvalidType, InvalidValue

__all__ = ["add_row", "cell_means", "check_cell_size", "emit_cell_row", "pool_cells"]


def cell_means(image: np.ndarray, cell_size: int = 4) -> np.ndarray:
    """Mean of every ``cell_size x cell_size`` cell, computed as the official MATLAB code.

    Parameters
    ----------
    image : ndarray, (H, W) or (H, W, C), float32
        Per-pixel feature planes. ``H, W >= cell_size``.
    cell_size : int, default 4
        Cell side in pixels (>= 1).

    Returns
    -------
    ndarray, (H // cell_size, W // cell_size[, C]), float32
        Cell means, with the same number of dimensions as ``image``.

    Notes
    -----
    Reproduces ``average_feature_region(I, cell_size)`` of the official code bit for bit:
    the single-precision integral image ``S = cumsum(cumsum(I, 1), 2)`` with a zero row and
    column in front, and for each cell ``((S[i1, j1] - S[i1, j0]) - S[i0, j1]) + S[i0, j0]``
    divided by ``cell_size**2``, where ``i0 = i1 - cell_size`` etc. Only the integral-image
    rows and columns at cell corners are formed (:func:`pool_cells`).

    Raises
    ------
    TypeError
        If ``image`` is not a float32 ndarray or ``cell_size`` not an integer.
    ValueError
        If ``image`` is not 2-D or 3-D, is smaller than one cell, or ``cell_size < 1``.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.float32:
        raise InvalidType(
            f"image must be a float32 ndarray, got {getattr(image, 'dtype', type(image).__name__)}"
        )
    if image.ndim not in (2, 3):
        raise InvalidValue(f"image must be (H, W) or (H, W, C), got shape {image.shape}")
    cell = check_cell_size(cell_size)
    rows, cols = image.shape[0] // cell, image.shape[1] // cell
    if rows < 1 or cols < 1:
        raise InvalidValue(f"image of shape {image.shape} is smaller than one {cell} x {cell} cell")
    planes = image if image.ndim == 3 else image[:, :, np.newaxis]
    means = pool_cells(np.ascontiguousarray(planes), cell)
    return means if image.ndim == 3 else means[:, :, 0]


@numba.njit(cache=True, nogil=True)
def pool_cells(planes: np.ndarray, cell: int) -> np.ndarray:  # pragma: no cover - compiled
    """Cell means ``(H // cell, W // cell, D)`` float32 of C-contiguous ``(H, W, D)`` float32.

    MATLAB's order in float32: running sums down each column (``cumsum(I, 1)``, kept at
    every cell's bottom row), then along each kept row (``cumsum(., 2)``, kept at every
    cell's right column), then the 4-term box sums of consecutive corner rows
    (:func:`add_row`, :func:`emit_cell_row`).
    """
    rows, cols, depth = planes.shape[0] // cell, planes.shape[1] // cell, planes.shape[2]
    flat = planes.reshape(planes.shape[0], planes.shape[1] * depth)
    down = np.zeros(cols * cell * depth, np.float32)
    corners = np.zeros((2, cols + 1, depth), np.float32)
    out = np.empty((rows, cols, depth), np.float32)
    for i in range(rows):
        for r in range(i * cell, (i + 1) * cell):
            add_row(down, flat[r])
        emit_cell_row(down, cell, corners, i, out)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def add_row(down: np.ndarray, row: np.ndarray) -> None:  # pragma: no cover - compiled
    """Running column sums: ``down += row[:down.size]`` (flat float32, one pixel row)."""
    for j in range(down.size):
        down[j] += row[j]


@numba.njit(cache=True, nogil=True, inline="always")
def emit_cell_row(
    down: np.ndarray, cell: int, corners: np.ndarray, i: int, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Cell row ``i`` of ``out`` (rows, cols, D) from the column sums ``down`` (cols*cell*D).

    Running sums of ``down`` along the row, kept at every cell's right column, give the
    integral image's corner row ``i + 1``; ``corners`` (2, cols + 1, D) holds it and
    corner row ``i`` (zero column first), alternating by the parity of ``i``.
    """
    cols, depth = out.shape[1], out.shape[2]
    upper, lower = corners[i % 2], corners[(i + 1) % 2]
    inv = np.float32(cell * cell)
    total = lower[0].copy()  # zeros
    for j in range(cols):
        for x in range(j * cell * depth, (j + 1) * cell * depth, depth):
            for d in range(depth):
                total[d] += down[x + d]
        lower[j + 1] = total
    for j in range(cols):
        for d in range(depth):
            box = ((lower[j + 1, d] - lower[j, d]) - upper[j + 1, d]) + upper[j, d]
            out[i, j, d] = box / inv


def check_cell_size(cell_size: object) -> int:
    """``cell_size`` as an int, or TypeError (not an integer) / ValueError (< 1)."""
    if isinstance(cell_size, bool) or not isinstance(cell_size, (int, np.integer)):
        raise InvalidType(f"cell_size must be an int, got {cell_size!r}")
    if cell_size < 1:
        raise InvalidValue(f"cell_size must be >= 1, got {cell_size}")
    return int(cell_size)
