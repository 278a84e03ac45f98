"""Scalar helpers for numba kernels that reproduce numpy's float32 / complex64 rounding.

numpy's complex64 multiply loop (SIMD, with fused multiply-adds) rounds
``(ar + i ai)(br + i bi)`` as ``fma(ar, br, -(ai bi))`` and ``fma(ar, bi, ai br)``; the
compiled kernels use :func:`cmul` so that their results stay bit-identical to the
numpy expressions they replaced.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["cmul", "fma32"]


@numba.njit(cache=True, nogil=True, inline="always")
def fma32(a: float, b: float, c: float) -> np.float32:  # pragma: no cover - compiled
    """``round32(a * b + c)`` for float32 values: the product is exact in float64."""
    return np.float32(np.float64(a) * np.float64(b) + np.float64(c))


@numba.njit(cache=True, nogil=True, inline="always")
def cmul(ar: float, ai: float, br: float, bi: float) -> tuple:  # pragma: no cover - compiled
    """Complex64 product ``(ar + i ai)(br + i bi)`` rounded as numpy's (fused multiply-add)."""
    return fma32(ar, br, -np.float32(ai * bi)), fma32(ar, bi, np.float32(ai * br))
