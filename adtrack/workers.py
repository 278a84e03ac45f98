"""One compute thread per worker process: the settings every process pool here shares.

Measurements and pools run one thread per process (``OMP_NUM_THREADS=1`` etc.):
BLAS/OpenMP pools are sized when numpy loads, so a worker must already have the
variables when it starts (:func:`one_thread_children`); OpenCV and torch pools can be
sized at any time (:func:`limit_threads`).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

import cv2

#: Environment of a one-thread process (BLAS/OpenMP pool sizes, read at start).
ONE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def limit_threads() -> None:
    """One compute thread in this process: OpenCV, torch (if imported) and later children."""
    os.environ.update(ONE_THREAD_ENV)
    cv2.setNumThreads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@contextlib.contextmanager
def one_thread_children() -> Iterator[None]:
    """Set :data:`ONE_THREAD_ENV` while processes are started (they inherit it); restore after."""
    saved = {name: os.environ.get(name) for name in ONE_THREAD_ENV}
    os.environ.update(ONE_THREAD_ENV)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
