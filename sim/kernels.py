"""Compiler settings shared by the camera model's numba kernels."""

from __future__ import annotations

from typing import Any

#: Options of the per-pixel kernels (``numba.njit(**VECTOR_KERNEL)``): cached on disk,
#: the GIL released, IEEE arithmetic on finite inputs (no NaN or infinity reaches them:
#: ``nnan``, ``ninf``, ``nsz`` only, no reassociation or approximate division), and
#: numpy's error model, whose absence of division checks lets the loops vectorise.
VECTOR_KERNEL: dict[str, Any] = dict(cache=True, nogil=True, error_model="numpy",
                                     fastmath={"nnan", "ninf", "nsz"})
