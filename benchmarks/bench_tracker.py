"""Tracker speed: FPS per preset on the shared sequences, one thread, frames preloaded.

Prints, per preset, the frames per second of the tracking loop (``init`` +
``update`` calls only) measured as process CPU time (one thread, so this is
the time one core needs, robust to other load on a shared machine) and as
wall-clock time, and the mean milliseconds per frame of each stage
(pretreatment, features, training, detection, scale; wall clock).  Run::

    python benchmarks/bench_tracker.py [--presets adtrack,bacf] [--frames 200]

Figures are wall-clock on one thread; on a shared machine compare ratios
within one run rather than absolute numbers across runs.  Each preset first
tracks a few frames untimed, so loading numba's compiled kernels from their
cache (or compiling them, on the very first run) stays out of the figures.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import adtrack  # noqa: E402
from adtrack.eval.datasets import load_otb_sequence, read_frame  # noqa: E402
from adtrack.tracker import STAGES  # noqa: E402

SEQUENCES = Path(__file__).resolve().parents[2] / "shared" / "data" / "sequences"
WARMUP_FRAMES = 10


def run(name: str, frames: list[np.ndarray], box: np.ndarray) -> tuple[float, float, dict]:
    """Track once; return CPU seconds, wall seconds and per-stage ms per frame."""
    tracker = adtrack.create(name)
    wall, cpu = time.perf_counter(), time.process_time()
    tracker.init(frames[0], box)
    for frame in frames[1:]:
        tracker.update(frame)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    stages = {k: 1e3 * v / len(frames) for k, v in tracker.stage_seconds.items()}
    return cpu, wall, stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default=",".join(adtrack.PRESETS))
    parser.add_argument("--frames", type=int, default=150, help="frames per sequence")
    parser.add_argument("--sequences", type=Path, default=SEQUENCES)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    if not args.sequences.is_dir():
        raise SystemExit(f"no sequences at {args.sequences} (the shared test data)")
    data = []
    for seq_dir in sorted(p.parent for p in args.sequences.glob("*/*/groundtruth_rect.txt")):
        seq = load_otb_sequence(seq_dir).head(args.frames)
        data.append((seq.name, [read_frame(p) for p in seq.frames], seq.ground_truth[0]))
    print(f"{len(data)} sequences, up to {args.frames} frames each, one thread")
    header = f"{'preset':16s} {'FPS cpu':>8s} {'ms cpu':>7s} {'FPS wall':>9s} " + " ".join(
        f"{s:>12s}" for s in STAGES
    )
    print(header)
    for name in args.presets.split(","):
        frames_total, cpu_total, wall_total = 0, 0.0, 0.0
        stage_sum = dict.fromkeys(STAGES, 0.0)
        run(name, data[0][1][:WARMUP_FRAMES], data[0][2])
        for _, frames, box in data:
            cpu, wall, stages = run(name, frames, box)
            frames_total += len(frames)
            cpu_total += cpu
            wall_total += wall
            for k in STAGES:
                stage_sum[k] += stages[k] * len(frames)
        cells = " ".join(f"{stage_sum[k] / frames_total:12.2f}" for k in STAGES)
        print(
            f"{name:16s} {frames_total / cpu_total:8.1f} {1e3 * cpu_total / frames_total:7.2f} "
            f"{frames_total / wall_total:9.1f} {cells}"
        )


if __name__ == "__main__":
    main()
