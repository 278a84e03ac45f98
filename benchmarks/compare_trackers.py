r"""Compare tracker specs in the closed loop (a sweep) and on recorded sequences (OPE).

For each tracker spec (presets, adapters, ``module:factory``, plugins; docs/trackers.md)
it runs, with the project's own code and nothing re-implemented:

- the closed-loop sweep of ``--scenarios`` x ``--seeds`` (:func:`scenarios.sweep.run_sweep`,
  resumable: ``OUT/loop``), summarised by :func:`scenarios.sweep_report.summary_rows`:
  lock fraction, DP, normalised DP with their 95 % t-intervals over the seeds, and the
  tracker's FPS in the loop (1000 / its mean thread-CPU milliseconds per frame, the
  ``stage_ms.tracker`` of each run's metrics.json, averaged over the runs);
- with ``--dataset``, the OPE benchmark on it (:func:`adtrack.eval.runner.run_bench`,
  ``OUT/ope``; ``--darken`` as ``adtrack bench --darken``), scored by
  :func:`adtrack.eval.report.score_tracker`: DP, AUC, normalised DP and FPS (frames over
  the thread-CPU seconds of ``update``).

and prints one markdown table per part::

    python benchmarks/compare_trackers.py --trackers adtrack,bacf,cv2_mil,dlib \\
        --seeds 0-9 --resolution 160x120 --dataset ../shared/data/sequences --out /tmp/cmp

FPS are CPU figures of one thread each (the workers run one thread each); on a shared
machine compare them within one run. Peers that are not dependencies (dlib,
opencv-contrib) need their packages importable, e.g. the side venv's site-packages on
``PYTHONPATH`` (docs/trackers.md, Adapters).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from adtrack.arguments import image_size  # noqa: E402
from adtrack.eval.darken import parse_darken  # noqa: E402
from adtrack.eval.report import score_tracker  # noqa: E402
from adtrack.eval.runner import BenchConfig, run_bench, tracker_folder  # noqa: E402
from scenarios.schema import scenario_names  # noqa: E402
from scenarios.sweep import SweepSpec, parse_seeds, parse_trackers, run_sweep  # noqa: E402
from scenarios.sweep_report import summary_rows  # noqa: E402
from scenarios.sweep_store import OK, read_records  # noqa: E402


def _interval(est: dict) -> str:
    if est["mean"] is None:
        return "-"
    if est["low"] is None:
        return f"{est['mean']:.3f}"
    return f"{est['mean']:.3f} [{est['low']:.3f}, {est['high']:.3f}]"


def loop_table(out: Path, spec: SweepSpec, workers: int) -> str:
    """Run (or resume) the sweep and return its comparison table."""
    run_sweep(spec, out, workers=workers, progress=True)
    records = read_records(out)
    rows = summary_rows(records)
    lines = ["| scenario | tracker | runs | lock fraction | DP | nDP | tracker FPS |",
             "|---|---|---:|---|---|---|---:|"]
    for row in rows:
        ms = [r["metrics"]["stage_ms"]["tracker"] for r in records
              if r["status"] == OK and r["scenario"] == row["scenario"]
              and r["tracker"] == row["tracker"]]
        fps = f"{1e3 / float(np.mean(ms)):.0f}" if ms and np.mean(ms) > 0 else "-"
        lines.append(f"| {row['scenario']} | {row['tracker']} | {row['runs'] - row['failed']} | "
                     f"{_interval(row['lock_fraction'])} | {_interval(row['dp'])} | "
                     f"{_interval(row['norm_dp'])} | {fps} |")
    return "\n".join(lines)


def ope_table(dataset: Path, out: Path, trackers: Sequence[str], workers: int,
              darken: str | None) -> str:
    """Run (or resume) the OPE benchmark and return its comparison table."""
    params, seed = parse_darken(darken) if darken else (None, 0)
    config = BenchConfig(dataset=dataset, out=out, trackers=tuple(trackers), workers=workers,
                         darken=params, darken_seed=seed)
    run = run_bench(config)
    lines = ["| tracker | sequences | DP | AUC | nDP | FPS |", "|---|---:|---:|---:|---:|---:|"]
    for name in trackers:
        result = score_tracker(name, config.results_dir / tracker_folder(name), run.sequences)
        scores = result.overall()
        if scores is None:
            lines.append(f"| {name} | 0 | - | - | - | - |")
            continue
        fps = "-" if result.fps is None else f"{result.fps:.0f}"
        lines.append(f"| {name} | {scores.sequences} | {scores.dp:.3f} | {scores.auc:.3f} | "
                     f"{scores.norm_dp:.3f} | {fps} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trackers", type=parse_trackers, required=True, metavar="SPECS")
    parser.add_argument("--scenarios", default=",".join(scenario_names()),
                        help="comma-separated scenarios (default: every built-in)")
    parser.add_argument("--seeds", type=parse_seeds, default=(0, 1, 2))
    parser.add_argument("--resolution", type=image_size, default=None, metavar="WxH")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="OPE dataset folder (default: loop only)")
    parser.add_argument("--darken", default=None, metavar="SEED|PRESET[:SEED]")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    spec = SweepSpec(scenarios=tuple(s.strip() for s in args.scenarios.split(",")),
                     seeds=args.seeds, trackers=args.trackers, resolution=args.resolution,
                     duration_s=args.duration)
    print("## Closed loop\n")
    print(loop_table(args.out / "loop", spec, args.workers), flush=True)
    if args.dataset is not None:
        print("\n## Recorded sequences (OPE)\n")
        print(ope_table(args.dataset, args.out / "ope", args.trackers, args.workers,
                        args.darken))
    return 0


if __name__ == "__main__":
    sys.exit(main())
