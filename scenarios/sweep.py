"""``adtrack sweep``: closed-loop runs of scenarios x trackers x seeds, resumable, local or on Ray.

A sweep is a plan of runs, one per (scenario, tracker, seed), each one
:func:`scenarios.runner.run` without video, in a worker: in-process for
``--workers 1``, a local process pool (spawned processes, one thread each) by
default, or Ray tasks (``--ray ADDRESS``; Ray is the optional extra ``ray``). A
worker returns the run's files and its result record to the driver, which saves
them into ``OUT`` (:mod:`scenarios.sweep_store`) as they come: a killed sweep
loses only the runs in progress, and the same command again runs only the
missing ones. A run that raises is recorded as failed, with its error. At the
end the driver writes the aggregate table and plots (:mod:`scenarios.sweep_report`).

Each run also measures its scene (:class:`SceneProbe`): the light level (mean
luminance of the camera frames) and the target size (median square root of the
visible ground-truth box area, pixels), for the plots against light and size.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import signal
import socket
import sys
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
from tqdm import tqdm

import adtrack
from adtrack.arguments import EXIT_INTERRUPTED, image_size, integer_at_least
from adtrack.enhancer import luminance
from adtrack.interface import check_spec
from adtrack.workers import ONE_THREAD_ENV, one_thread_children
from envs.loop import CONTROLLERS
from scenarios.sweep_store import FAILED, OK, SweepStore

if TYPE_CHECKING:
    from envs.loop import LoopStep, PursuitLoop
    from scenarios.records import FrameRecord

#: Most seeds one ``--seeds`` value may give.
MAX_SEEDS = 100_000
#: How to install the optional Ray extra.
RAY_INSTALL = "pip install 'adtrack-testbed[ray]' (Ray 2.60: pip install 'ray[default]==2.60.0')"


class SweepError(RuntimeError):
    """A sweep that cannot start (e.g. Ray missing or unreachable)."""


# ----------------------------------------------------------------------------- parsing


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``0-99`` (inclusive range), ``0,3,7`` or a mix (``0-4,10``), in the given order.

    Raises
    ------
    ValueError
        Naming the item that is not a seed (an integer >= 0) or a range ``A-B``
        with ``A <= B``, a repeated seed, or too many seeds.
    """
    seeds: list[int] = []
    for item in text.split(","):
        item = item.strip()
        low, dash, high = item.partition("-")
        try:
            first = int(low)
            last = int(high) if dash else first
        except ValueError:
            raise ValueError(f"seeds: {item!r} in {text!r} is neither a seed (an integer >= 0) "
                             f"nor a range A-B; e.g. 0-99, 0,3,7 or 0-4,10") from None
        if last < first:
            raise ValueError(f"seeds: range {item!r} runs backwards ({first} > {last})")
        if len(seeds) + last - first + 1 > MAX_SEEDS:
            raise ValueError(f"seeds: {text!r} gives more than {MAX_SEEDS} seeds")
        seeds.extend(range(first, last + 1))
    repeated = sorted({s for s, n in collections.Counter(seeds).items() if n > 1})
    if repeated:
        raise ValueError(f"seeds: {text!r} repeats seed {', '.join(map(str, repeated[:5]))}")
    return tuple(seeds)


def parse_trackers(text: str) -> tuple[str, ...]:
    """Tracker specs from ``adtrack,bacf,examples.my_tracker:make``.

    Each is a spec of :mod:`adtrack.interface` (preset, adapter, ``module:factory`` or
    plugin name); it stays a string, resolved in the worker that runs it.

    Raises
    ------
    ValueError
        Naming an unknown, malformed or repeated spec (the message lists the names).
    """
    names = tuple(name.strip() for name in text.split(","))
    for name in names:
        try:
            check_spec(name)
        except ValueError as exc:
            raise ValueError(f"trackers: {exc} (in {text!r})") from None
    if len(set(names)) != len(names):
        raise ValueError(f"trackers: {text!r} names a tracker twice")
    return names


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep (the command line of ``adtrack sweep``).

    Attributes
    ----------
    scenarios : tuple of str
        Built-in scenario names or ``.yaml`` paths (the name is the file's stem).
    seeds : tuple of int
        Episode seeds, >= 0.
    trackers : tuple of str
        Tracker specs (:func:`parse_trackers`).
    controller : {"ibvs", "oracle"}
    resolution : (int, int) or None
        Camera ``(width, height)``, pixels (None: each scenario's).
    duration_s : float or None
        Simulated seconds of every run (None: each scenario's).
    """

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    trackers: tuple[str, ...] = ("adtrack",)
    controller: str = "ibvs"
    resolution: tuple[int, int] | None = None
    duration_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("scenarios", "seeds", "trackers"):
            values = getattr(self, name)
            if not values:
                raise ValueError(f"SweepSpec.{name} must not be empty")
            if len(set(values)) != len(values):
                raise ValueError(f"SweepSpec.{name} must not repeat a value, got {values!r}")
        bad = [s for s in self.seeds if not isinstance(s, int) or isinstance(s, bool) or s < 0]
        if bad:
            raise ValueError(f"SweepSpec.seeds must be integers >= 0, got {bad[0]!r}")
        parse_trackers(",".join(self.trackers))
        if self.controller not in CONTROLLERS:
            raise ValueError(f"SweepSpec.controller must be one of {CONTROLLERS}, "
                             f"got {self.controller!r}")
        if self.resolution is not None and (
                len(self.resolution) != 2 or any(int(v) != v or v <= 0
                                                 for v in self.resolution)):
            raise ValueError(f"SweepSpec.resolution must be (width, height) > 0 pixels, "
                             f"got {self.resolution!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s)
                                                and self.duration_s > 0):
            raise ValueError(f"SweepSpec.duration_s must be > 0 seconds, got {self.duration_s!r}")


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep, as sent to a worker (picklable, self-contained).

    ``scenario_text`` carries a scenario file's YAML (None for a built-in name) so
    that workers on other machines need not see the file.
    """

    scenario: str
    scenario_file: str
    scenario_text: str | None
    tracker: str
    controller: str
    seed: int
    resolution: tuple[int, int] | None
    duration_s: float | None
    scratch: str | None = None

    def describe(self) -> dict[str, Any]:
        """The run's identity and settings, as written into its result record."""
        return {"scenario": self.scenario, "scenario_file": self.scenario_file,
                "tracker": self.tracker, "controller": self.controller, "seed": self.seed,
                "resolution": None if self.resolution is None else list(self.resolution),
                "duration_s": self.duration_s}


@dataclass(frozen=True)
class _PlannedScenario:
    name: str
    source: str
    text: str | None
    fingerprint: str


def _plan_scenario(source: str, spec: SweepSpec) -> _PlannedScenario:
    """Load and validate a scenario with the sweep's overrides (errors name file and key)."""
    from scenarios.runner import RunOptions, configured_scenario
    from scenarios.schema import load_scenario

    scenario = load_scenario(source)
    configured_scenario(RunOptions(scenario=source, controller=spec.controller,
                                   resolution=spec.resolution, duration_s=spec.duration_s))
    text = None
    if Path(source).suffix in (".yaml", ".yml"):
        text = Path(source).read_text(encoding="utf-8")
    digest = hashlib.sha256(json.dumps(scenario.to_dict(), sort_keys=True).encode()).hexdigest()
    return _PlannedScenario(scenario.name, source, text, digest[:16])


def plan(spec: SweepSpec, scratch: Path | None = None
         ) -> tuple[list[RunTask], dict[str, Any]]:
    """The runs of a sweep, seed-major (an early stop leaves every cell some seeds).

    Returns the tasks and the settings that every invocation on the same ``OUT``
    must share (:meth:`scenarios.sweep_store.SweepStore.prepare`).

    Raises
    ------
    ValueError, FileNotFoundError
        For a bad scenario (file, key and value named) or two scenarios of one name.
    """
    scenarios = [_plan_scenario(source, spec) for source in spec.scenarios]
    names = collections.Counter(s.name for s in scenarios)
    twice = [name for name, n in names.items() if n > 1]
    if twice:
        raise ValueError(f"scenarios: two scenarios are named {twice[0]!r} (a file's name is "
                         f"its stem): rename one")
    tasks = [RunTask(scenario=s.name, scenario_file=s.source, scenario_text=s.text,
                     tracker=tracker, controller=spec.controller, seed=seed,
                     resolution=spec.resolution, duration_s=spec.duration_s,
                     scratch=None if scratch is None else str(scratch))
             for seed in spec.seeds for s in scenarios for tracker in spec.trackers]
    settings = {"controller": spec.controller,
                "resolution": None if spec.resolution is None else list(spec.resolution),
                "duration_s": spec.duration_s,
                "scenarios": {s.name: s.fingerprint for s in scenarios}}
    return tasks, settings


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


def _serial_outcomes(tasks: Sequence[RunTask]) -> Generator[RunOutcome, None, None]:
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


def _pool_outcomes(tasks: Sequence[RunTask], workers: int) -> Generator[RunOutcome, None, None]:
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


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SweepError(f"--ray needs Ray, an optional extra: {RAY_INSTALL}") from None
    return ray


def _ray_outcomes(
    tasks: Sequence[RunTask], address: str | None
) -> Generator[RunOutcome, None, None]:
    """Runs as Ray tasks of one CPU each.

    ``address`` is passed to ``ray.init``: ``"auto"`` (a running cluster this machine
    belongs to), ``"local"`` (start a local instance for this sweep), ``"ray://host:port"``
    (Ray Client); None uses the Ray session this process has already initialised.
    """
    ray = _import_ray()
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


# ----------------------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep invocation did.

    ``planned`` runs in the plan; ``earlier`` found finished in ``OUT``; ``ran`` by
    this invocation; ``failed`` runs of the plan recorded as failed; ``interrupted``
    when Ctrl-C stopped it; ``report`` the aggregate table (None without results).
    """

    planned: int
    earlier: int
    ran: int
    failed: int
    interrupted: bool
    report: Path | None


def run_sweep(spec: SweepSpec, out: Path, *, workers: int | None = None,
              ray_address: str | None = None, use_ray: bool = False, progress: bool = True,
              retry_failed: bool = False) -> SweepSummary:
    """Run the missing runs of a sweep into ``out`` and write the aggregate report.

    Parameters
    ----------
    spec : SweepSpec
    out : Path
        Output directory (:mod:`scenarios.sweep_store`); finished runs there are kept.
    workers : int or None
        Local workers: 1 runs in this process, N > 1 on a process pool (default: the
        CPUs available).
    ray_address : str or None
        With ``use_ray``: the address for ``ray.init`` (``"local"``, ``"auto"``,
        ``"host:port"``, ``"ray://host:port"``); None uses the Ray session already
        initialised in this process (and leaves it running).
    use_ray : bool
        Run the runs as Ray tasks instead of local workers.
    progress : bool
        Show a tqdm progress bar.
    retry_failed : bool
        Repeat the runs recorded as failed.
    """
    from scenarios.sweep_report import write_report

    workers = available_cpus() if workers is None else workers
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if use_ray:
        _import_ray()  # fail before touching OUT when the extra is missing
    store = SweepStore(Path(out))
    tasks, settings = plan(spec, scratch=None if use_ray else store.scratch)
    with store:
        store.prepare(settings)
        todo = [t for t in tasks if not _finished(store, t, retry_failed)]
        if not use_ray:
            store.scratch.mkdir(exist_ok=True)
        if use_ray:
            outcomes = _ray_outcomes(todo, ray_address)
        elif workers == 1 or len(todo) <= 1:
            outcomes = _serial_outcomes(todo)
        else:
            outcomes = _pool_outcomes(todo, min(workers, len(todo)))
        ran, interrupted = _collect(store, outcomes, len(tasks), len(tasks) - len(todo),
                                    progress)
        failed = sum(1 for t in tasks
                     if (r := store.finished(t.scenario, t.tracker, t.seed)) is not None
                     and r["status"] == FAILED)
        report = write_report(store.out)
    return SweepSummary(planned=len(tasks), earlier=len(tasks) - len(todo), ran=ran,
                        failed=failed, interrupted=interrupted, report=report)


def _finished(store: SweepStore, task: RunTask, retry_failed: bool) -> bool:
    record = store.finished(task.scenario, task.tracker, task.seed)
    return record is not None and not (retry_failed and record["status"] == FAILED)


def _collect(store: SweepStore, outcomes: Generator[RunOutcome, None, None], total: int,
             initial: int, progress: bool) -> tuple[int, bool]:
    """Save outcomes as they come, with a progress bar; returns (saved, interrupted)."""
    saved = failed = 0
    bar = tqdm(total=total, initial=initial, unit="run", desc="sweep", disable=not progress,
               dynamic_ncols=True)
    try:
        for outcome in outcomes:
            store.save(outcome.record, outcome.files)
            saved += 1
            failed += outcome.record["status"] == FAILED
            bar.set_postfix(failed=failed, refresh=False)
            bar.update(1)
    except KeyboardInterrupt:
        return saved, True
    finally:
        outcomes.close()  # stops the runs in progress, if any
        bar.close()
    return saved, False


# ----------------------------------------------------------------------------- command line


def _argument(parse: Any) -> Any:
    """An argparse type from a parser raising ValueError (argparse then shows the message)."""
    def convert(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    convert.__name__ = parse.__name__
    return convert


def _positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"must be > 0 seconds, got {text!r}")
    return value


def _sweep_command(args: argparse.Namespace) -> int:
    from scenarios.sweep_report import write_report
    from scenarios.sweep_store import SweepStoreError

    out = Path(args.out)
    if args.report_only:
        if args.scenarios or args.seeds is not None:
            raise ValueError("--report-only rebuilds the report from the results in --out: "
                             "give no SCENARIO or --seeds")
        print(f"report in {write_report(out)}")
        return 0
    if not args.scenarios:
        raise ValueError("give at least one SCENARIO (a built-in name, see 'adtrack "
                         "scenarios', or a .yaml path)")
    if args.seeds is None:
        raise ValueError("--seeds is required, e.g. --seeds 0-99, 0,3,7 or 0-4,10")
    spec = SweepSpec(scenarios=tuple(args.scenarios), seeds=args.seeds, trackers=args.trackers,
                     controller=args.controller, resolution=args.resolution,
                     duration_s=args.duration)
    try:
        summary = run_sweep(spec, out, workers=args.workers, ray_address=args.ray,
                            use_ray=args.ray is not None, progress=not args.quiet,
                            retry_failed=args.retry_failed)
    except (SweepError, SweepStoreError) as exc:
        print(f"adtrack sweep: error: {exc}", file=sys.stderr)
        return 2
    done = summary.earlier + summary.ran
    print(f"sweep: {done} of {summary.planned} runs finished ({summary.earlier} earlier, "
          f"{summary.ran} now), {summary.failed} failed")
    if summary.report is not None:
        print(f"report in {summary.report}")
    if summary.interrupted:
        print("interrupted: the same command resumes the sweep")
        return EXIT_INTERRUPTED
    return 1 if summary.failed else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` sub-command."""
    parser = subparsers.add_parser(
        "sweep", help="run scenarios x trackers x seeds (resumable; process pool or Ray)",
        description="Run every (scenario, tracker, seed) closed-loop without video, save each "
                    "run's result as it finishes (a killed sweep resumes with the same "
                    "command) and write the aggregate table and plots into --out. Exit code 1 "
                    "when a run failed, 130 when interrupted. See docs/sweeps.md.")
    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="built-in scenario names (see 'adtrack scenarios') or .yaml paths")
    parser.add_argument("--seeds", type=_argument(parse_seeds), default=None, metavar="SEEDS",
                        help="seeds: a range 0-99 (inclusive), a list 0,3,7 or both 0-4,10")
    parser.add_argument("--trackers", type=_argument(parse_trackers), default=("adtrack",),
                        metavar="SPECS", help=f"comma-separated tracker specs: presets "
                                              f"({', '.join(sorted(adtrack.PRESETS))}), "
                                              f"adapters (cv2_mil, dlib, static), "
                                              f"module:factory or plugin names "
                                              f"(docs/trackers.md; default: adtrack)")
    parser.add_argument("--controller", choices=CONTROLLERS, default="ibvs",
                        help="ibvs (servo on the tracked box) or oracle (on the ground truth)")
    parser.add_argument("--resolution", type=image_size, default=None, metavar="WxH",
                        help="camera resolution of every run (default: each scenario's)")
    parser.add_argument("--duration", type=_argument(_positive_float), default=None,
                        metavar="SECONDS", help="simulated seconds of every run (default: "
                                                "each scenario's)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer_at_least(1), default=None, metavar="N",
                       help=f"local worker processes, one thread each; 1 runs in this process "
                            f"(default: the CPUs available, here {available_cpus()})")
    where.add_argument("--ray", default=None, metavar="ADDRESS",
                       help="run the runs as Ray tasks: auto (the cluster this machine is in), "
                            "local (start a local Ray), ray://HOST:PORT (Ray Client); needs "
                            "the extra: pip install 'adtrack-testbed[ray]'")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (results, run directories, report); finished "
                             "runs there are kept and not repeated")
    parser.add_argument("--retry-failed", action="store_true",
                        help="repeat the runs recorded as failed")
    parser.add_argument("--report-only", action="store_true",
                        help="only rebuild the table and plots from the results in --out")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=_sweep_command)


__all__ = ["RunOutcome", "RunTask", "SceneProbe", "SweepError", "SweepSpec", "SweepSummary",
           "available_cpus", "execute", "failed_outcome", "parse_seeds", "parse_trackers",
           "plan", "register", "run_sweep"]
