"""Sweep throughput: runs per minute of one small sweep with 1 and 2 local workers and on Ray.

The same sweep (default: ``urban_night_car`` and ``bridge_occlusion``, seeds 0-3,
ADTrack, 160x120, 2 s per run: 8 runs) goes into a fresh output directory per
backend with :func:`scenarios.sweep.run_sweep`:

* ``--workers 1``: the runs one after the other in this process;
* ``--workers 2``: a pool of two spawned worker processes (start-up included);
* Ray: a local Ray instance with 2 CPUs started here (``ray.init`` timed apart; the
  sweep's time includes Ray starting its worker processes), skipped without Ray.

Each figure is wall time from the call to the written report. The load average
before and after is printed: the figures mean little on a machine busy with other
work. The results of the backends are checked to be equal (apart from timing).

Run: ``.venv/bin/python benchmarks/bench_sweep.py`` (``--help`` for the sweep).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from adtrack.arguments import image_size  # noqa: E402
from scenarios.sweep import SweepSpec, parse_seeds, parse_trackers, run_sweep  # noqa: E402

#: Metrics that measure time (left out when comparing the backends' results).
TIMING = ("camera_fps", "realtime_factor", "stage_ms")


def _load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _results(out: Path) -> dict[str, object]:
    records = {}
    for path in sorted((out / "results").glob("*.json")):
        record = json.loads(path.read_text())
        for key in ("wall_s", "worker", "traceback"):
            record.pop(key)
        for key in TIMING:
            (record["metrics"] or {}).pop(key, None)
        records[path.name] = record
    return records


def _timed(spec: SweepSpec, root: Path, label: str, **backend: object) -> tuple[float, dict]:
    out = root / label
    start = time.perf_counter()
    summary = run_sweep(spec, out, progress=False, **backend)
    wall = time.perf_counter() - start
    if summary.ran != summary.planned or summary.failed:
        raise SystemExit(f"{label}: {summary}")
    print(f"{label:<14} {summary.ran} runs in {wall:6.1f} s: "
          f"{60 * summary.ran / wall:6.1f} runs/min   ({_load()})", flush=True)
    return summary.ran / wall, _results(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=["urban_night_car", "bridge_occlusion"])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-3"))
    parser.add_argument("--trackers", type=parse_trackers, default=("adtrack",))
    parser.add_argument("--resolution", type=image_size, default=(160, 120))
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray figure")
    args = parser.parse_args()
    spec = SweepSpec(scenarios=tuple(args.scenarios), seeds=args.seeds, trackers=args.trackers,
                     resolution=args.resolution, duration_s=args.duration)
    width, height = spec.resolution
    print(f"sweep: {len(spec.scenarios)} scenarios x {len(spec.trackers)} trackers x "
          f"{len(spec.seeds)} seeds at {width}x{height}, {spec.duration_s:g} s per run; "
          f"{os.cpu_count()} CPUs, {_load()}")
    with tempfile.TemporaryDirectory(prefix="bench_sweep-") as tmp:
        root = Path(tmp)
        rates = {}
        rates["1 worker"], reference = _timed(spec, root, "1 worker", workers=1)
        rates["2 workers"], results = _timed(spec, root, "2 workers", workers=2)
        same = {"2 workers": results == reference}
        if not args.no_ray:
            try:
                import ray
            except ImportError:
                print("Ray: not installed (pip install -e '.[ray]'), skipped")
            else:
                start = time.perf_counter()
                ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
                print(f"Ray init       {time.perf_counter() - start:6.1f} s (not counted)")
                try:
                    rates["Ray, 2 CPUs"], results = _timed(spec, root, "Ray 2 CPUs",
                                                           use_ray=True)
                finally:
                    ray.shutdown()
                same["Ray, 2 CPUs"] = results == reference
    for label, rate in rates.items():
        if label != "1 worker":
            print(f"{label} / 1 worker: {rate / rates['1 worker']:.2f}x"
                  f"   (results equal to 1 worker's: {'yes' if same[label] else 'NO'})")


if __name__ == "__main__":
    main()
