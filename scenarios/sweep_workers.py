"""The runs of a sweep: one run in a worker, and the backends that run many.

:func:`execute` runs one :class:`~scenarios.sweep_plan.RunTask` (with a
:class:`SceneProbe`) and returns a :class:`RunOutcome`: its result record and run files.
The backends yield outcomes as runs finish: in this process, on a local pool of spawned
processes (one thread each; a pool whose worker process dies is replaced), or as Ray
tasks. Everything public is re-exported by :mod:`scenarios.sweep`.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import multiprocessing
import os
import signal
import socket
import tempfile
import time
import traceback
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adtrack.enhancer import luminance
from adtrack.workers import ONE_THREAD_ENV, one_thread_children
from scenarios.sweep_plan import RunTask
from scenarios.sweep_store import FAILED, OK

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop
    from scenarios.records import FrameRecord

#: How to install the optional Ray extra.
RAY_INSTALL = "pip install 'adtrack-testbed[ray]' (Ray 2.60: pip install 'ray[default]==2.60.0')"


class SweepError(RuntimeError):
    """A sweep that cannot start (e.g. Ray missing or unreachable)."""


# ----------------------------------------------------------------------------- one run


class SceneProbe:
    """Run observer measuring the light level and target size of a run (metrics block ``scene``).

    Per frame: the mean Rec. 601 luminance of the camera image (0 black .. 1 white),
    the mean luminance inside the visible ground-truth box, and the target size
    ``sqrt(w * h)`` of that box (pixels), when the target has visible pixels.
    """

    name = "scene"

    def __init__(self) -> None:
        self._frame_luma: list[float] = []
        self._target_luma: list[float] = []
        self._sizes: list[float] = []

    def on_frame(self, loop: PursuitLoop, step: LoopStep, record: FrameRecord) -> None:
        """Add the frame's luminance and, when the target is visible, its box statistics."""
        luma = luminance(step.image.astype(np.float64) / 255.0)
        self._frame_luma.append(float(luma.mean()))
        x, y, w, h = record.truth_box
        if not (math.isfinite(x) and w > 0 and h > 0):
            return
        self._sizes.append(math.sqrt(w * h))
        rows, cols = luma.shape
        top, left = max(0, math.floor(y)), max(0, math.floor(x))
        bottom, right = min(rows, math.ceil(y + h)), min(cols, math.ceil(x + w))
        if bottom > top and right > left:
            self._target_luma.append(float(luma[top:bottom, left:right].mean()))

    def finish(self, run_dir: Path) -> dict[str, Any]:
        """The frame statistics of a probe run.

        ``light_level`` (mean frame luminance), ``target_luminance`` (mean inside the visible box),
        ``target_size_px`` (median), ``visible_frames``.
        """
        return {
            "light_level": float(np.mean(self._frame_luma)) if self._frame_luma else None,
            "target_luminance": float(np.mean(self._target_luma)) if self._target_luma
            else None,
            "target_size_px": float(np.median(self._sizes)) if self._sizes else None,
            "visible_frames": len(self._sizes),
        }


@dataclass(frozen=True)
class RunOutcome:
    """What a worker returns: the result record and the run directory's files."""

    record: dict[str, Any]
    files: dict[str, bytes] = field(default_factory=dict)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def failed_outcome(task: RunTask, error: BaseException | str, trace: str | None = None,
                   wall_s: float | None = None) -> RunOutcome:
    """The outcome of a run that raised (or whose worker died)."""
    message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return RunOutcome({**task.describe(), "status": FAILED, "error": message,
                       "traceback": trace, "metrics": None, "wall_s": wall_s,
                       "worker": _worker_name()})


def execute(task: RunTask) -> RunOutcome:
    """Run one task in this process; an exception becomes a failed outcome."""
    import cv2

    from scenarios.runner import RunOptions, run

    cv2.setNumThreads(1)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f".{task.scenario}-{task.tracker}-{task.seed}-",
                                     dir=task.scratch) as tmp:
        try:
            scenario = task.scenario
            if task.scenario_text is not None:
                scenario = str(Path(tmp, f"{task.scenario}.yaml"))
                Path(scenario).write_text(task.scenario_text, encoding="utf-8")
            result = run(RunOptions(scenario=scenario, tracker=task.tracker,
                                    controller=task.controller, seed=task.seed,
                                    out=Path(tmp, "run"), video=False, progress=False,
                                    resolution=task.resolution, duration_s=task.duration_s),
                         observers=[SceneProbe()])
        except Exception as exc:
            return failed_outcome(task, exc, traceback.format_exc(),
                                  time.perf_counter() - start)
        metrics = result.metrics
        metrics["run"]["scenario_file"] = task.scenario_file
        (result.directory / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n",
                                                       encoding="utf-8")
        files = {p.name: p.read_bytes() for p in sorted(result.directory.iterdir())
                 if p.is_file()}
    record = {**task.describe(), "status": OK, "error": None, "traceback": None,
              "metrics": metrics, "wall_s": time.perf_counter() - start,
              "worker": _worker_name()}
    return RunOutcome(record, files)


# ----------------------------------------------------------------------------- backends


def serial_outcomes(tasks: Sequence[RunTask]) -> Generator[RunOutcome, None, None]:
    """Runs one after the other in this process."""
    for task in tasks:
        yield execute(task)


#: True while a local pool worker runs a task (Ctrl-C then stops the run).
_busy = False


def _init_worker() -> None:
    """Local pool workers: one OpenCV thread; Ctrl-C stops a run, an idle worker ignores it."""
    import cv2

    signal.signal(signal.SIGINT, _interrupt_if_busy)
    cv2.setNumThreads(1)


def _interrupt_if_busy(signum: int, frame: object) -> None:
    if _busy:
        raise KeyboardInterrupt


def _execute_in_pool(task: RunTask) -> RunOutcome:
    """:func:`execute` in a pool worker (an interrupted run cleans up and returns nothing)."""
    global _busy
    _busy = True
    try:
        return execute(task)
    finally:
        _busy = False


def pool_outcomes(tasks: Sequence[RunTask], workers: int) -> Generator[RunOutcome, None, None]:
    """Runs on a pool of ``workers`` spawned processes (a new pool if a worker process dies)."""
    queue = collections.deque(tasks)
    with one_thread_children():
        while queue:
            yield from _pool_pass(queue, workers)


def _pool_pass(queue: collections.deque[RunTask], workers: int) -> Iterator[RunOutcome]:
    """Take tasks from ``queue`` onto a new pool until it is empty or a worker process dies."""
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker)
    running: dict[Future[RunOutcome], RunTask] = {}
    try:
        while queue or running:
            while queue and len(running) < workers:
                task = queue.popleft()
                running[pool.submit(_execute_in_pool, task)] = task
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            died = []
            for future in done:
                task = running.pop(future)
                error = future.exception()
                if isinstance(error, BrokenProcessPool):
                    died.append(task)
                elif error is not None:
                    yield failed_outcome(task, error)
                else:
                    yield future.result()
            if died:
                died += running.values()
                running.clear()
                names = ", ".join(f"{t.scenario}/{t.tracker}/seed{t.seed}" for t in died)
                for task in died:
                    yield failed_outcome(task, f"a worker process died while these runs were in "
                                               f"progress: {names} (--retry-failed repeats them)")
                return
    finally:
        if running:  # interrupted: stop the runs in progress (they are repeated on resume)
            for child in set(multiprocessing.active_children()) - before:
                if child.pid is None:  # not started
                    continue
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child.pid, signal.SIGINT)
        pool.shutdown(wait=True, cancel_futures=True)


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SweepError(f"--ray needs Ray, an optional extra: {RAY_INSTALL}") from None
    return ray


def ray_outcomes(
    tasks: Sequence[RunTask], address: str | None
) -> Generator[RunOutcome, None, None]:
    """Runs as Ray tasks of one CPU each.

    ``address`` is passed to ``ray.init``: ``"auto"`` (a running cluster this machine
    belongs to), ``"local"`` (start a local instance for this sweep), ``"ray://host:port"``
    (Ray Client); None uses the Ray session this process has already initialised.
    """
    ray = import_ray()
    own = address is not None
    if own:
        if ray.is_initialized():
            raise SweepError("Ray is already initialised in this process: pass "
                             "ray_address=None to use that session")
        extra = {"include_dashboard": False} if address == "local" else {}
        try:
            ray.init(address=address, log_to_driver=False, **extra)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise SweepError(f"--ray {address}: cannot connect to Ray: {exc}") from exc
    elif not ray.is_initialized():
        raise SweepError("ray_address=None needs a Ray session initialised in this process")
    pending: list[Any] = []
    try:
        remote = ray.remote(num_cpus=1, runtime_env={"env_vars": ONE_THREAD_ENV})(execute)
        tasks_of = {remote.remote(task): task for task in tasks}
        pending = list(tasks_of)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    outcome = failed_outcome(tasks_of[ref], exc)
                yield outcome
    finally:
        for ref in pending:
            ray.cancel(ref)
        if own:
            ray.shutdown()


def available_cpus() -> int:
    """CPUs this process may use (the default number of local workers)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


__all__ = ["RAY_INSTALL", "RunOutcome", "SceneProbe", "SweepError", "available_cpus",
           "execute", "failed_outcome"]
