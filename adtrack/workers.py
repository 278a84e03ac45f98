"""One compute thread per worker process: the settings every process pool here shares.

Measurements and pools run one thread per process (``OMP_NUM_THREADS=1`` etc.):
BLAS/OpenMP pools are sized when numpy loads, so a worker must already have the
variables when it starts (:func:`one_thread_children`); OpenCV and torch pools can be
sized at any time (:func:`limit_threads`). A worker ends with its parent
(:func:`die_with_parent`), so a killed bench or sweep leaves no process computing.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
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


#: ``prctl`` option: the signal a process receives when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _parent_death_signal(sig: int) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent dies; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, period_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(period_s)
    os._exit(1)


def die_with_parent(parent_pid: int, *, period_s: float = 0.5) -> None:
    """End this (worker) process as soon as the process ``parent_pid`` dies, even by kill -9.

    On Linux the kernel sends ``SIGKILL`` on the parent's death (``prctl(PR_SET_PDEATHSIG)``);
    elsewhere, or if that call fails, a daemon thread checks every ``period_s`` seconds
    whether the process has been re-parented and exits it. Call it first thing in a pool
    initializer, with the parent's ``os.getpid()`` passed from the parent: if the parent
    has already died, this process exits at once.
    """
    if not _parent_death_signal(signal.SIGKILL):
        threading.Thread(target=_watch_parent, args=(parent_pid, period_s),
                         name="parent-watchdog", daemon=True).start()
    if os.getppid() != parent_pid:  # died before the signal was armed
        os._exit(1)
