r"""Paired differences between two trackers over the same closed-loop runs of sweeps.

Two trackers flown on the same (scenario, seed) see the same world, targets and noise
until their tracks differ, so the per-seed difference of a metric has a much narrower
interval than the two trackers' separate intervals. This reads the finished runs of one
or more sweep directories (``adtrack sweep --out DIR``; a tracker's runs may sit in
another directory than its reference's), pairs ``--tracker`` with ``--reference`` on
every (scenario, seed) both have, and prints per scenario the mean difference with its
95 % t-interval (:func:`scenarios.sweep_report.estimate`), the number of pairs, and how
many seeds are better, equal and worse::

    python benchmarks/paired_sweeps.py /work/runs/cmp_faithful/loop /work/runs/cmp_plus/loop \
        --tracker adtrack_plus --reference adtrack --metric lock_fraction

Metrics are the numbers of a run's ``metrics.json`` (``lock_fraction``, ``norm_dp``,
``dp``, ``mean_iou``, ``longest_loss_s``, ...). Runs that failed are left out.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from scenarios.sweep_report import estimate
from scenarios.sweep_store import OK, read_records


def run_values(dirs: Sequence[Path], tracker: str, metric: str) -> dict[tuple[str, int], float]:
    """``metric`` of every finished run of ``tracker``, keyed by (scenario, seed)."""
    values: dict[tuple[str, int], float] = {}
    for folder in dirs:
        for record in read_records(folder):
            if record["tracker"] != tracker or record["status"] != OK:
                continue
            value = (record.get("metrics") or {}).get(metric)
            if isinstance(value, (int, float)) and math.isfinite(value):
                values[(record["scenario"], int(record["seed"]))] = float(value)
    return values


def paired_table(dirs: Sequence[Path], tracker: str, reference: str, metric: str) -> str:
    """A markdown table of the paired differences ``tracker - reference`` per scenario."""
    mine, theirs = run_values(dirs, tracker, metric), run_values(dirs, reference, metric)
    by_scenario: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for key in sorted(set(mine) & set(theirs)):
        by_scenario[key[0]].append((mine[key], theirs[key]))
    lines = [f"| scenario | pairs | {reference} | {tracker} | difference [95 %] | "
             "better / equal / worse |", "|---|---:|---:|---:|---|---|"]
    for scenario, pairs in sorted(by_scenario.items()):
        diff = estimate([a - b for a, b in pairs], bounds=None)
        interval = "" if diff.low is None else f" [{diff.low:+.3f}, {diff.high:+.3f}]"
        better = sum(a > b for a, b in pairs)
        equal = sum(a == b for a, b in pairs)
        lines.append(f"| {scenario} | {len(pairs)} | {sum(b for _, b in pairs) / len(pairs):.3f}"
                     f" | {sum(a for a, _ in pairs) / len(pairs):.3f} | {diff.mean:+.3f}"
                     f"{interval} | {better} / {equal} / {len(pairs) - better - equal} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="sweep output directories")
    parser.add_argument("--tracker", required=True)
    parser.add_argument("--reference", required=True)
    parser.add_argument("--metric", default="lock_fraction")
    args = parser.parse_args(argv)
    try:
        print(paired_table(args.dirs, args.tracker, args.reference, args.metric))
    except (OSError, ValueError) as exc:
        print(f"paired_sweeps: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
