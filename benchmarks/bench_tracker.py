"""Tracker speed: FPS per preset on the shared sequences, one thread, frames preloaded.

Prints, per preset, the frames per second of the tracking loop (``init`` +
``update`` calls only) measured as the thread's CPU time (one thread, so this
is the time one core needs, robust to other load on a shared machine), its
ratio to the first preset's, the wall-clock FPS, and the mean milliseconds per
frame of each stage (pretreatment, features, training, detection, scale; wall
clock, so inflated by other load).  Run::

    python benchmarks/bench_tracker.py [--presets adtrack,bacf] [--frames 200] [--repeats 3] \
        [--baseline CHECKOUT]

With ``--repeats N`` every preset tracks all sequences N times, the presets taking
turns, and the fastest repeat of each is reported (load on a shared machine only
ever slows a repeat down).  Compare ratios within one run rather than absolute
numbers across runs.  Each preset first tracks a few frames untimed, so loading
numba's compiled kernels from their cache (or compiling them, on the very first
run) stays out of the figures.  ``--baseline CHECKOUT`` also imports the ``adtrack``
package of another checkout (e.g. a ``git worktree`` of an older commit) and runs every
preset with both, taking turns, so old and new code are compared within one run; the
baseline's rows are marked ``(baseline)`` and the ratio column is then new over baseline.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import adtrack  # noqa: E402
from adtrack.eval.datasets import load_otb_sequence, read_frame  # noqa: E402
from adtrack.tracker import STAGES  # noqa: E402

SEQUENCES = Path(__file__).resolve().parents[2] / "shared" / "data" / "sequences"
WARMUP_FRAMES = 10


def import_baseline(checkout: Path) -> Callable[[str], object]:
    """``create`` of the ``adtrack`` package in ``checkout``, imported beside this one.

    The modules of the other copy are loaded while ``checkout`` leads ``sys.path`` and the
    current ``adtrack`` modules are set aside, then the current ones are put back; the
    two copies keep their own module objects (``adtrack`` imports at module level).
    """
    if not (checkout / "adtrack" / "__init__.py").is_file():
        raise SystemExit(f"--baseline {checkout}: no adtrack package there")
    ours = {k: sys.modules.pop(k) for k in list(sys.modules) if k.split(".")[0] == "adtrack"}
    sys.path.insert(0, str(checkout))
    try:
        import adtrack as baseline  # the other checkout's copy
    finally:
        sys.path.remove(str(checkout))
        for k in [k for k in sys.modules if k.split(".")[0] == "adtrack"]:
            del sys.modules[k]
        sys.modules.update(ours)
    if Path(baseline.__file__).resolve().parent != (checkout / "adtrack").resolve():
        raise SystemExit(f"--baseline {checkout}: imported {baseline.__file__} instead")
    return baseline.create


def run(name: str, frames: list[np.ndarray], box: np.ndarray,
        create: Callable[[str], object] = adtrack.create) -> tuple[float, float, dict]:
    """Track once; return thread CPU seconds, wall seconds and per-stage ms per frame."""
    tracker: Any = create(name)
    wall, cpu = time.perf_counter(), time.thread_time()
    tracker.init(frames[0], box)
    for frame in frames[1:]:
        tracker.update(frame)
    cpu, wall = time.thread_time() - cpu, time.perf_counter() - wall
    stages = {k: 1e3 * v / len(frames) for k, v in tracker.stage_seconds.items()}
    return cpu, wall, stages


def run_all(name: str, data: list, create: Callable[[str], object] = adtrack.create
            ) -> tuple[int, float, float, dict[str, float]]:
    """Track every sequence once: frames, CPU and wall seconds, stage ms summed over frames."""
    frames_total, cpu_total, wall_total = 0, 0.0, 0.0
    stage_sum = dict.fromkeys(STAGES, 0.0)
    for _, frames, box in data:
        cpu, wall, stages = run(name, frames, box, create)
        frames_total += len(frames)
        cpu_total += cpu
        wall_total += wall
        for k in STAGES:
            stage_sum[k] += stages[k] * len(frames)
    return frames_total, cpu_total, wall_total, stage_sum


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default=",".join(adtrack.PRESETS))
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence")
    parser.add_argument("--sequences", type=Path, default=SEQUENCES)
    parser.add_argument(
        "--repeats", type=int, default=1, help="runs per preset; the fastest counts"
    )
    parser.add_argument(
        "--baseline", type=Path, default=None,
        help="checkout whose adtrack package is run beside this one (old code)",
    )
    args = parser.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be at least 1, got {args.repeats}")
    cv2.setNumThreads(1)
    if not args.sequences.is_dir():
        raise SystemExit(f"no sequences at {args.sequences} (the shared test data)")
    data = []
    for seq_dir in sorted(p.parent for p in args.sequences.glob("*/*/groundtruth_rect.txt")):
        seq = load_otb_sequence(seq_dir).head(args.frames)
        data.append((seq.name, [read_frame(p) for p in seq.frames], seq.ground_truth[0]))
    presets = args.presets.split(",")
    baseline = import_baseline(args.baseline) if args.baseline is not None else None
    makers: dict[str, tuple[str, Callable[[str], object]]] = {}
    for name in presets:
        if baseline is not None:
            makers[f"{name} (baseline)"] = (name, baseline)
        makers[name] = (name, adtrack.create)
    print(f"{len(data)} sequences, up to {args.frames} frames each, one thread, "
          f"best of {args.repeats}")
    for name, create in makers.values():
        run(name, data[0][1][:WARMUP_FRAMES], data[0][2], create)
    best: dict[str, tuple[int, float, float, dict[str, float]]] = {}
    for _ in range(args.repeats):
        for label, (name, create) in makers.items():
            result = run_all(name, data, create)
            if label not in best or result[1] < best[label][1]:
                best[label] = result
    width = max(16, *(len(label) for label in makers))
    header = f"{'preset':{width}s} {'FPS cpu':>8s} {'ms cpu':>7s} {'ratio':>6s} {'FPS wall':>9s} "
    header += " ".join(f"{s:>12s}" for s in STAGES)
    print(header)
    first = next(iter(makers))
    for label, (name, _) in makers.items():
        frames_total, cpu_total, wall_total, stage_sum = best[label]
        fps = frames_total / cpu_total
        reference = f"{name} (baseline)" if args.baseline is not None else first
        ref_fps = best[reference][0] / best[reference][1]
        cells = " ".join(f"{stage_sum[k] / frames_total:12.2f}" for k in STAGES)
        print(
            f"{label:{width}s} {fps:8.1f} {1e3 * cpu_total / frames_total:7.2f} "
            f"{fps / ref_fps:6.3f} {frames_total / wall_total:9.1f} {cells}"
        )

if __name__ == "__main__":
    main()
