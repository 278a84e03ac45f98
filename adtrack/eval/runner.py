"""The benchmark runner: every tracker on every sequence, OTB-format results, resumable.

Output layout under ``OUT``::

    OUT/run.json                          conditions of the run (low-light model, seed)
    OUT/results/<tracker>/<seq>.txt       one x,y,w,h line per frame, 1-based (OTB)
    OUT/results/<tracker>/<seq>_time.txt  seconds of tracking CPU time per frame
    OUT/cache/<preset>-seed<S>-<hash>/    night frames when --darken is used

Both result files are written to temporary names and renamed into place (time file
first), so a sequence counts as **done** only when both exist and each has exactly one
line per frame; an interrupted run resumes where it stopped.

Timing covers only ``tracker.init`` / ``tracker.update``: frames are decoded (and, with
the low-light model, darkened and cached) outside the timed region. The clock is the
thread's CPU time (``time.thread_time``), which on a machine shared with other work
measures the tracker rather than the load; with one thread per worker it equals wall
time on an idle machine. Worker processes run one thread each: ``OMP_NUM_THREADS``,
``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` are set to 1 for them and they call
``cv2.setNumThreads(1)``.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from adtrack.errors import InvalidType, InvalidValue
from adtrack.eval.darken import MODEL_VERSION, LowLightParams, darken_sequence
from adtrack.eval.datasets import DatasetError, Problem, Sequence, discover, read_frame
from adtrack.eval.trackers import resolve_tracker
from adtrack.fields import check_fields, invalid, meta_of, required, spec
from adtrack.files import atomic_write
from adtrack.interface import Tracker
from adtrack.workers import die_with_parent, one_thread_children

RESULTS_DIR = "results"


@dataclass(frozen=True)
class BenchConfig:
    """What to run and where.

    With ``workers`` > 0 the workers are started with ``spawn`` (a calling script needs
    the ``if __name__ == "__main__":`` guard). ``dataset`` and ``out`` may be given as
    strings; they are stored as paths.
    """

    dataset: Path = required("Dataset folder (see adtrack.eval.datasets.discover).")
    out: Path = required("Output folder.")
    trackers: tuple[str, ...] = required("Tracker names or module:factory specs (see "
                                         "adtrack.eval.trackers), each once.", min_items=1)
    workers: int = spec(1, "Worker processes, one thread each; 0 runs in this process.",
                        low=0)
    sequences: tuple[str, ...] | None = spec(None, "Shell patterns of sequence names to keep; "
                                                   "null keeps all.")
    max_frames: int | None = spec(None, "Track only the first this many frames of each "
                                        "sequence.", unit="frames", low=1)
    darken: LowLightParams | None = field(default=None, metadata=meta_of(
        "Low-light model applied to every frame; null evaluates the frames as they are."))
    darken_seed: int = spec(0, "Seed of the low-light noise.", low=0)
    seq_config: Path | None = spec(None, "Sub-sequence frame ranges (UAV123 configSeqs.m or "
                                         "JSON).")
    attribute_names: tuple[str, ...] | None = spec(None, "Attribute column names overriding "
                                                         "the dataset's.")
    cache_dir: Path | None = spec(None, "Where night frames are cached; null: out / cache.")
    progress: bool = spec(True, "Show a progress bar on standard error.")

    def __post_init__(self) -> None:
        check_fields(self)
        object.__setattr__(self, "dataset", Path(self.dataset))
        object.__setattr__(self, "out", Path(self.out))
        if any(not t for t in self.trackers):
            invalid(self, "trackers", "a list of non-empty names")
        if len(set(self.trackers)) != len(self.trackers):
            invalid(self, "trackers", "a list of names that do not repeat")

    @property
    def results_dir(self) -> Path:
        """``out / "results"``."""
        return self.out / RESULTS_DIR

    def conditions(self) -> dict:
        """The settings that change what a result file means (stored in ``run.json``)."""
        darken = None
        if self.darken is not None:
            darken = {"model": MODEL_VERSION, **asdict(self.darken), "seed": self.darken_seed}
        return {"darken": darken}


# --------------------------------------------------------------------------- result files


def tracker_folder(tracker: str) -> str:
    """Folder name of a tracker's results (``module:factory`` specs become ``module_factory``)."""
    return tracker.replace(":", "_").replace("/", "_")


def result_paths(results_dir: Path, tracker: str, sequence: str) -> tuple[Path, Path]:
    """``(boxes file, time file)`` of one tracker on one sequence."""
    folder = Path(results_dir) / tracker_folder(tracker)
    return folder / f"{sequence}.txt", folder / f"{sequence}_time.txt"


def _count_lines(path: Path) -> int:
    with path.open("rb") as fh:
        return sum(1 for line in fh if line.strip())


def is_done(results_dir: Path, tracker: str, sequence: Sequence) -> bool:
    """True when both result files exist with one line per frame of ``sequence``."""
    boxes, times = result_paths(results_dir, tracker, sequence.name)
    return (
        boxes.is_file()
        and times.is_file()
        and _count_lines(boxes) == len(sequence)
        and _count_lines(times) == len(sequence)
    )


def write_result(
    results_dir: Path, tracker: str, sequence: str, boxes: np.ndarray, seconds: np.ndarray
) -> None:
    """Write boxes (OTB format, 1-based) and per-frame seconds, each atomically.

    Parameters
    ----------
    boxes : ndarray, shape (N, 4)
        0-based ``(x, y, w, h)``; written with 1 added to ``x`` and ``y``.
    seconds : ndarray, shape (N,)
        Tracking time of each frame.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    seconds = np.asarray(seconds, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 4 or seconds.shape != (boxes.shape[0],):
        raise InvalidValue(f"need (N, 4) boxes and (N,) seconds; "
                           f"got {boxes.shape}, {seconds.shape}")
    one_based = boxes + np.array([1.0, 1.0, 0.0, 0.0])
    box_path, time_path = result_paths(results_dir, tracker, sequence)
    atomic_write(time_path, "".join(f"{s:.9f}\n" for s in seconds))
    atomic_write(box_path, "".join(",".join(f"{v:.4f}" for v in row) + "\n" for row in one_based))


# --------------------------------------------------------------------------- tracking


@dataclass(frozen=True)
class JobOutcome:
    """What happened to one (tracker, sequence) pair."""

    tracker: str
    sequence: str
    frames: int = 0
    seconds: float = 0.0
    error: str | None = None


def _box_of(result: object, tracker: str, frame: int) -> tuple[float, ...]:
    box = getattr(result, "box", None)
    if box is None:
        raise InvalidType(
            f"{tracker}.update returned {type(result).__name__} without .box at frame {frame}"
        )
    values = tuple(float(v) for v in box)
    if len(values) != 4:
        raise InvalidType(f"{tracker}.update gave a box of {len(values)} values at frame {frame}")
    return values


def track_sequence(
    factory: Callable[[], Tracker], sequence: Sequence, *, name: str = "tracker"
) -> tuple[np.ndarray, np.ndarray]:
    """Run one tracker over one sequence (one-pass evaluation).

    The tracker is initialised on frame 0 with the ground-truth box, which is also the
    reported box of frame 0 (as in the OTB protocol).

    Returns
    -------
    boxes : ndarray, shape (N, 4), float64
        0-based ``(x, y, w, h)`` per frame.
    seconds : ndarray, shape (N,), float64
        Thread CPU seconds spent in ``init`` (frame 0) and ``update`` (later frames).

    Raises
    ------
    DatasetError
        If a frame cannot be read.
    ValueError
        If the first frame has no valid ground truth to initialise from.
    """
    init_box = sequence.ground_truth[0]
    if not (np.isfinite(init_box).all() and init_box[2] > 0 and init_box[3] > 0):
        raise InvalidValue(
            f"sequence {sequence.name}: the first frame has no valid ground-truth box to "
            "initialise from"
        )
    tracker = factory()
    boxes = np.empty((len(sequence), 4))
    seconds = np.empty(len(sequence))
    for i, path in enumerate(sequence.frames):
        frame = read_frame(path)
        if i == 0:
            x, y, w, h = (float(v) for v in init_box)
            box = (x, y, w, h)
            t0 = time.thread_time()
            tracker.init(frame, box)
            seconds[0] = time.thread_time() - t0
            boxes[0] = box
            continue
        t0 = time.thread_time()
        result = tracker.update(frame)
        seconds[i] = time.thread_time() - t0
        boxes[i] = _box_of(result, name, i)
    return boxes, seconds


def _run_job(tracker: str, sequence: Sequence, results_dir: Path) -> JobOutcome:
    try:
        boxes, seconds = track_sequence(resolve_tracker(tracker), sequence, name=tracker)
    except Exception as exc:  # a failing tracker or frame must not stop the other jobs
        return JobOutcome(tracker, sequence.name, error=f"{type(exc).__name__}: {exc}")
    write_result(results_dir, tracker, sequence.name, boxes, seconds)
    return JobOutcome(tracker, sequence.name, len(sequence), float(seconds.sum()))


def _darken_job(
    sequence: Sequence, params: LowLightParams, seed: int, cache: Path
) -> tuple[str, Sequence | None, str | None]:
    try:
        return sequence.name, darken_sequence(sequence, params, seed, cache), None
    except (DatasetError, OSError) as exc:
        return sequence.name, None, str(exc)


def _init_worker(parent_pid: int) -> None:
    """Pool workers: end with the parent, leave Ctrl-C to it (it stops them), one thread."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


class _Inline:
    """Executor stand-in running each call immediately in this process."""

    def submit(self, fn: Callable, *args: object) -> Future:
        future: Future = Future()
        future.set_result(fn(*args))
        return future


@contextlib.contextmanager
def _executor(workers: int) -> Iterator[ProcessPoolExecutor | _Inline]:
    if workers == 0:
        previous = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            yield _Inline()
        finally:
            cv2.setNumThreads(previous)
        return
    before = set(multiprocessing.active_children())
    with one_thread_children():
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
    try:
        yield pool
    except BaseException:  # Ctrl-C or an error: start nothing more, stop the busy workers
        pool.shutdown(wait=False, cancel_futures=True)
        workers_started = set(multiprocessing.active_children()) - before
        for child in workers_started:
            child.terminate()
        for child in workers_started:
            child.join(timeout=5.0)
        pool.shutdown(wait=True)
        raise
    pool.shutdown(wait=True)


@dataclass
class BenchRun:
    """Outcome of :func:`run_bench`.

    Attributes
    ----------
    sequences : list of Sequence
        The sequences evaluated (after filters and the frame limit).
    problems : list of Problem
        Sequences that could not be loaded, darkened or tracked, with the reason.
    outcomes : list of JobOutcome
        The jobs run now (not those skipped as done).
    skipped : int
        Jobs already done by an earlier run.
    pending : int
        Jobs this run had to do (done now, failed, or left by an interruption).
    interrupted : bool
        Ctrl-C stopped the run: the jobs in ``outcomes`` finished (their results are
        kept), the others were not started or were stopped; running again resumes.
    """

    sequences: list[Sequence] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    outcomes: list[JobOutcome] = field(default_factory=list)
    skipped: int = 0
    pending: int = 0
    interrupted: bool = False


def _check_conditions(config: BenchConfig) -> None:
    record = config.out / "run.json"
    wanted = config.conditions()
    if record.is_file():
        stored = json.loads(record.read_text())
        if stored != wanted:
            raise InvalidValue(
                f"{config.out} holds results made under other conditions ({stored}); this run "
                f"asks for {wanted}: choose another --out or delete {config.out / RESULTS_DIR}"
            )
    else:
        atomic_write(record, json.dumps(wanted, indent=2) + "\n")


def load_sequences(config: BenchConfig) -> tuple[list[Sequence], list[Problem]]:
    """Discover the configured sequences and apply the frame limit."""
    scan = discover(
        config.dataset,
        names=config.sequences,
        config=config.seq_config,
        attribute_names=config.attribute_names,
    )
    sequences = [s.head(config.max_frames) for s in scan.sequences]
    return sequences, list(scan.problems)


def run_bench(config: BenchConfig, log: Callable[[str], None] | None = None) -> BenchRun:
    """Run every configured tracker on every sequence, skipping pairs already done.

    Parameters
    ----------
    config : BenchConfig
    log : callable, optional
        Receives one line per problem; default writes to standard error.

    Returns
    -------
    BenchRun
        With ``interrupted`` set when Ctrl-C stopped it: no job is started after the
        interruption, busy workers are terminated, and finished results are kept (a
        later run resumes from them).

    Raises
    ------
    ValueError
        If a tracker name is unknown, the dataset has no sequence, or ``out`` holds
        results made under other conditions.
    """
    say = log or (lambda msg: tqdm.write(msg, file=sys.stderr))
    for tracker in config.trackers:
        resolve_tracker(tracker)
    sequences, problems = load_sequences(config)
    run = BenchRun(sequences=sequences, problems=problems)
    for p in problems:
        say(f"skipping sequence {p.where}: {p.message}")
    _check_conditions(config)
    pending = [
        (t, s) for s in sequences for t in config.trackers if not is_done(config.results_dir, t, s)
    ]
    run.skipped = len(sequences) * len(config.trackers) - len(pending)
    run.pending = len(pending)
    if not pending:
        return run
    _remove_stale_temporaries(config.results_dir)
    try:
        _run_pending(config, pending, run, say)
    except KeyboardInterrupt:
        run.interrupted = True
    return run


def _remove_stale_temporaries(results_dir: Path) -> None:
    """Delete the temporary files of result writes that a killed run left (``.NAME.*.tmp``)."""
    for tmp in Path(results_dir).glob("*/.*.tmp"):
        with contextlib.suppress(OSError):
            tmp.unlink()


def _run_pending(
    config: BenchConfig,
    pending: list[tuple[str, Sequence]],
    run: BenchRun,
    say: Callable[[str], None],
) -> None:
    """Darken (if asked) and track the pending pairs, adding outcomes to ``run`` as they come.

    Ctrl-C propagates as KeyboardInterrupt after the pool has stopped (no job started
    afterwards, busy workers terminated); outcomes already received stay in ``run``.
    """
    sequences = run.sequences
    with _executor(config.workers) as pool:
        by_name = {s.name: s for s in sequences}
        if config.darken is not None:
            cache = config.cache_dir or config.out / "cache"
            needed = sorted({s for _, s in pending}, key=lambda n: n.name)
            futures = [
                pool.submit(_darken_job, s, config.darken, config.darken_seed, cache)
                for s in needed
            ]
            bar = tqdm(total=len(futures), desc="darken", unit="seq", disable=not config.progress)
            for future in as_completed(futures):
                name, night, error = future.result()
                bar.update()
                if night is None:
                    run.problems.append(Problem(name, f"low-light model: {error}"))
                    say(f"skipping sequence {name}: {error}")
                    del by_name[name]
                else:
                    by_name[name] = night
            bar.close()
        jobs = [(t, by_name[s.name]) for t, s in pending if s.name in by_name]
        futures = [pool.submit(_run_job, t, s, config.results_dir) for t, s in jobs]
        bar = tqdm(total=len(futures), desc="bench", unit="seq", disable=not config.progress)
        for future in as_completed(futures):
            outcome = future.result()
            run.outcomes.append(outcome)
            bar.update()
            if outcome.error:
                run.problems.append(
                    Problem(outcome.sequence, f"{outcome.tracker}: {outcome.error}")
                )
                say(f"{outcome.tracker} failed on {outcome.sequence}: {outcome.error}")
            else:
                fps = outcome.frames / outcome.seconds if outcome.seconds > 0 else float("inf")
                bar.set_postfix_str(f"{outcome.tracker} {outcome.sequence} {fps:.0f} fps")
        bar.close()
