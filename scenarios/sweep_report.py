"""The aggregate of a sweep: a table per scenario x tracker and plots against light and size.

Written into ``OUT`` by :func:`write_report` (after every sweep, and by ``adtrack
sweep --report-only``) from the result records alone:

``results.md``
    The table (runs, failures, lock fraction, DP and AUC as mean over seeds with a
    95 % confidence interval, runs with a loss and their median first-loss time,
    light level, target size), the plots and the failed runs with their errors.
``summary.csv``, ``summary.json``
    The same rows (JSON also holds the binned curves of the plots and the failures).
``plots/vs_light_level.png``, ``plots/vs_target_size.png``
    Lock fraction and DP against the runs' light level and target size
    (:class:`scenarios.sweep.SceneProbe`): runs of all scenarios pooled and cut into
    bins of equal counts; per tracker the bin mean with its confidence interval.

Confidence intervals are Student-t intervals of the mean over runs (seeds),
``mean +- t(0.975, n - 1) * s / sqrt(n)``, clipped to [0, 1] (all three metrics are
fractions); none for fewer than two runs.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from adtrack.files import atomic_write
from scenarios.sweep_store import FAILED, OK, read_records, read_settings

#: Confidence level of the intervals.
CONFIDENCE = 0.95
#: Metrics with intervals (fractions in [0, 1]; keys of metrics.json).
METRICS = ("lock_fraction", "dp", "auc", "norm_dp")
#: Metrics plotted against the scene quantities.
PLOTTED = ("lock_fraction", "dp")
#: Scene quantities of the plots (keys of the ``scene`` block) and their axis labels.
QUANTITIES = {"light_level": "light level (mean frame luminance, 0..1)",
              "target_size_px": "target size sqrt(w h) (px)"}
#: Bins per scene quantity (fewer when there are fewer distinct values).
BINS = 5
LABELS = {"lock_fraction": "lock fraction (IoU >= 0.3)", "dp": "DP (centre error <= 20 px)",
          "auc": "AUC", "norm_dp": "normalised DP (centre error <= 0.2 target sizes)"}


@dataclass(frozen=True)
class Estimate:
    """Mean of ``n`` values with its confidence interval (None when undefined)."""

    mean: float | None
    low: float | None
    high: float | None
    n: int


def estimate(values: Sequence[float | None],
             bounds: tuple[float, float] | None = (0.0, 1.0)) -> Estimate:
    """Mean and :data:`CONFIDENCE` t-interval (None and NaN values left out).

    The interval is clipped to ``bounds`` (default: fractions in [0, 1]; None: not
    clipped, e.g. for episode rewards or times).
    """
    data = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(data)
    if n == 0:
        return Estimate(None, None, None, 0)
    mean = float(data.mean())
    if n < 2:
        return Estimate(mean, None, None, n)
    sem = float(stats.sem(data))
    low, high = (mean, mean) if sem == 0 else stats.t.interval(CONFIDENCE, n - 1, loc=mean,
                                                               scale=sem)
    if bounds is not None:
        low, high = max(bounds[0], low), min(bounds[1], high)
    return Estimate(mean, float(low), float(high), n)


def _scene(record: Mapping[str, Any], quantity: str) -> float | None:
    value = (record.get("metrics") or {}).get("scene", {}).get(quantity)
    return None if value is None else float(value)


def summary_rows(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, tracker), sorted by scenario then tracker.

    ``runs`` counts finished runs, ``failed`` those that raised; the statistics are
    over the others: ``lock_fraction``, ``dp``, ``auc``, ``norm_dp`` (:class:`Estimate`
    as a dict; ``norm_dp`` is missing from runs recorded before it existed),
    ``mean_iou`` (mean), ``lost_runs`` (runs with a ground-truth loss),
    ``first_loss_s`` (median first-loss time of those, seconds), ``light_level``
    (mean) and ``target_size_px`` (median of the runs' medians).
    """
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for record in records:
        groups.setdefault((record["scenario"], record["tracker"]), []).append(record)
    rows = []
    for (scenario, tracker), group in sorted(groups.items()):
        ok = [r["metrics"] for r in group if r["status"] == OK]
        losses = [m["first_loss_s"] for m in ok if m["first_loss_s"] is not None]
        light = [v for r in group if (v := _scene(r, "light_level")) is not None]
        sizes = [v for r in group if (v := _scene(r, "target_size_px")) is not None]
        row: dict[str, Any] = {"scenario": scenario, "tracker": tracker, "runs": len(group),
                               "failed": len(group) - len(ok)}
        for metric in METRICS:
            row[metric] = asdict(estimate([m.get(metric) for m in ok]))
        row["mean_iou"] = float(np.mean([m["mean_iou"] for m in ok])) if ok else None
        row["lost_runs"] = len(losses)
        row["first_loss_s"] = float(np.median(losses)) if losses else None
        row["light_level"] = float(np.mean(light)) if light else None
        row["target_size_px"] = float(np.median(sizes)) if sizes else None
        rows.append(row)
    return rows


def binned(records: Sequence[Mapping[str, Any]], quantity: str, metric: str,
           bins: int = BINS) -> dict[str, Any]:
    """A metric against a scene quantity: bins of equal counts over all runs, per tracker.

    Returns ``{"edges": [...], "trackers": {tracker: [{"x": mean quantity, "n", "mean",
    "low", "high"}, ...]}}`` (bins a tracker has no run in are left out).
    """
    points = [(r["tracker"], x, r["metrics"][metric]) for r in records
              if r["status"] == OK and (x := _scene(r, quantity)) is not None
              and r["metrics"][metric] is not None]
    if not points:
        return {"edges": [], "trackers": {}}
    xs = np.array([x for _, x, _ in points])
    edges = np.unique(np.quantile(xs, np.linspace(0.0, 1.0, bins + 1)))
    if len(edges) == 1:
        edges = np.array([edges[0], edges[0]])
    index = np.clip(np.searchsorted(edges, xs, side="right") - 1, 0, len(edges) - 2)
    curves: dict[str, list[dict[str, Any]]] = {}
    for tracker in sorted({t for t, _, _ in points}):
        curve = []
        for b in range(len(edges) - 1):
            chosen = [k for k, (t, _, _) in enumerate(points) if t == tracker and index[k] == b]
            if chosen:
                est = estimate([points[k][2] for k in chosen])
                curve.append({"x": float(np.mean(xs[chosen])), **asdict(est)})
        curves[tracker] = curve
    return {"edges": [float(e) for e in edges], "trackers": curves}


# ----------------------------------------------------------------------------- files


def write_report(out: Path) -> Path:
    """Write the table, summaries and plots of the results in ``out``; returns results.md.

    Raises
    ------
    FileNotFoundError
        When ``out`` holds no sweep results.
    """
    out = Path(out)
    records = read_records(out)
    settings = read_settings(out) or {}
    rows = summary_rows(records)
    curves = {quantity: {metric: binned(records, quantity, metric) for metric in PLOTTED}
              for quantity in QUANTITIES}
    failures = [{key: r[key] for key in ("scenario", "tracker", "seed", "error")}
                for r in records if r["status"] == FAILED]
    plots = {quantity: Path("plots", f"vs_{quantity.removesuffix('_px')}.png")
             for quantity in QUANTITIES}
    for quantity, relative in plots.items():
        atomic_write(out / relative, _plot(quantity, curves[quantity]))
    summary = {"settings": settings, "confidence": CONFIDENCE, "rows": rows, "bins": curves,
               "failures": failures}
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    atomic_write(out / "summary.csv", _csv(rows))
    path = out / "results.md"
    atomic_write(path, _markdown(settings, rows, failures, plots, len(records)))
    return path


def _flat(row: Mapping[str, Any]) -> dict[str, Any]:
    flat = {key: row[key] for key in ("scenario", "tracker", "runs", "failed")}
    for metric in METRICS:
        for part in ("mean", "low", "high"):
            flat[f"{metric}_{part}"] = row[metric][part]
    for key in ("mean_iou", "lost_runs", "first_loss_s", "light_level", "target_size_px"):
        flat[key] = row[key]
    return flat


def _csv(rows: Sequence[Mapping[str, Any]]) -> str:
    buffer = io.StringIO()
    flats = [_flat(row) for row in rows]
    columns = list(flats[0]) if flats else ["scenario", "tracker", "runs", "failed"]
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: "" if v is None else v for k, v in flat.items()} for flat in flats)
    return buffer.getvalue()


def _number(value: float | None, digits: int = 3, unit: str = "") -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def _interval(est: Mapping[str, Any]) -> str:
    if est["mean"] is None:
        return "-"
    if est["low"] is None:
        return f"{est['mean']:.3f}"
    return f"{est['mean']:.3f} [{est['low']:.3f}, {est['high']:.3f}]"


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _markdown(settings: Mapping[str, Any], rows: Sequence[Mapping[str, Any]],
              failures: Sequence[Mapping[str, Any]], plots: Mapping[str, Path],
              total: int) -> str:
    resolution = settings.get("resolution")
    duration = settings.get("duration_s")
    lines = [
        "# Sweep results", "",
        f"{total} runs ({len(failures)} failed); controller {settings.get('controller', '-')}, "
        f"resolution {'x'.join(map(str, resolution)) if resolution else 'as in each scenario'}"
        f", duration {f'{duration:g} s' if duration else 'as in each scenario'}.", "",
        f"Lock fraction, DP, normalised DP (nDP: centre error at most 0.2 of the target's "
        f"width and height, the same at every resolution) and AUC: mean over the runs "
        f"(seeds) with the {CONFIDENCE:.0%} t-interval in brackets (clipped to [0, 1]). "
        f"Lost: runs with a "
        f"ground-truth loss (IoU < 0.1 for 0.5 s); first loss: their median time. Light: "
        f"mean frame luminance (0..1); size: median sqrt(w h) of the visible target box.", "",
        "| scenario | tracker | runs | failed | lock fraction | DP | nDP | AUC | lost "
        "| first loss | light | size |",
        "|---|---|---:|---:|---|---|---|---|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['scenario']} | {row['tracker']} | {row['runs']} | {row['failed']} | "
            f"{_interval(row['lock_fraction'])} | {_interval(row['dp'])} | "
            f"{_interval(row['norm_dp'])} | {_interval(row['auc'])} | {row['lost_runs']} | "
            f"{_number(row['first_loss_s'], 2, ' s')} | {_number(row['light_level'], 4)} | "
            f"{_number(row['target_size_px'], 1, ' px')} |")
    lines += ["", "## Plots", ""]
    lines += [f"![{QUANTITIES[q]}]({p.as_posix()})" for q, p in plots.items()]
    if failures:
        lines += ["", "## Failed runs", "", "| scenario | tracker | seed | error |",
                  "|---|---|---:|---|"]
        lines += [f"| {f['scenario']} | {f['tracker']} | {f['seed']} | {_cell(f['error'])} |"
                  for f in failures]
    return "\n".join(lines) + "\n"


def _plot(quantity: str, curves: Mapping[str, Mapping[str, Any]]) -> bytes:
    """PNG of the plotted metrics against ``quantity`` (one panel per metric)."""
    from matplotlib.figure import Figure

    label = QUANTITIES[quantity]
    figure = Figure(figsize=(9.0, 3.6), layout="constrained")
    for axes, metric in zip(figure.subplots(1, len(PLOTTED)), PLOTTED, strict=True):
        for tracker, curve in curves[metric]["trackers"].items():
            x = np.array([p["x"] for p in curve])
            mean = np.array([p["mean"] for p in curve])
            low = np.array([p["mean"] if p["low"] is None else p["low"] for p in curve])
            high = np.array([p["mean"] if p["high"] is None else p["high"] for p in curve])
            axes.errorbar(x, mean, yerr=np.vstack([mean - low, high - mean]), marker="o",
                          capsize=3, label=tracker)
        axes.set_ylim(-0.02, 1.02)
        axes.set_xlabel(label)
        axes.set_ylabel(LABELS[metric])
        axes.grid(alpha=0.3)
        if curves[metric]["trackers"]:
            axes.legend(title="tracker", fontsize="small")
        else:
            axes.text(0.5, 0.5, "no finished runs", ha="center", transform=axes.transAxes)
    figure.suptitle(f"{', '.join(LABELS[m].split(' (')[0] for m in PLOTTED)} vs "
                    f"{label.split(' (')[0]}: bin means, {CONFIDENCE:.0%} CI")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


__all__ = ["CONFIDENCE", "Estimate", "binned", "estimate", "summary_rows", "write_report"]
