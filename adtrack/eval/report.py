"""Scoring result folders and writing the OPE report: summary.json, table, plots.

Results are read from OTB-format folders, ``RESULTS/<tracker>/<seq>.txt`` (one
``x,y,w,h`` line per frame, comma/tab/space separated, 1-based unless told otherwise),
with optional ``<seq>_time.txt`` timing sidecars (one number per frame: seconds, as
written by this toolkit and by pytracking). A folder of ``<seq>.txt`` files alone is read
as the results of one tracker named after the folder.

Tracker FPS is the total number of timed frames divided by their total seconds (the
frame-weighted rate over sequences); per-sequence FPS is that sequence's frames over its
seconds. Scores are fractions in ``[0, 1]``; dataset scores average the per-sequence
curves (see :mod:`adtrack.eval.metrics`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from adtrack.eval.datasets import DatasetError, Problem, Sequence, read_annotation
from adtrack.eval.metrics import (
    CENTER_THRESHOLDS,
    OVERLAP_THRESHOLDS,
    Scores,
    average_scores,
    score_sequence,
)
from adtrack.files import atomic_write


@dataclass(frozen=True)
class SequenceResult:
    """One tracker's scores on one sequence.

    Attributes
    ----------
    scores : Scores
    frames : int
        Frames in the result (= frames of the sequence).
    seconds : float or None
        Total tracking seconds from the time sidecar; None when there is none.
    """

    scores: Scores
    frames: int
    seconds: float | None

    @property
    def fps(self) -> float | None:
        """Frames per second, or None without timing."""
        if self.seconds is None:
            return None
        return self.frames / self.seconds if self.seconds > 0 else math.inf


@dataclass
class TrackerResult:
    """One tracker's results over a dataset.

    Attributes
    ----------
    name : str
    sequences : dict of str to SequenceResult
        Scored sequences, in dataset order.
    missing : dict of str to str
        Sequences that could not be scored, with the reason.
    """

    name: str
    sequences: dict[str, SequenceResult] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)

    def overall(self, names: Iterable[str] | None = None) -> Scores | None:
        """Average scores over ``names`` (default all scored); None if none is scored."""
        chosen = self.sequences if names is None else [n for n in names if n in self.sequences]
        scores = [self.sequences[n].scores for n in chosen]
        return average_scores(scores) if scores else None

    @property
    def fps(self) -> float | None:
        """Timed frames over timed seconds, or None when nothing is timed."""
        timed = [(r.frames, r.seconds) for r in self.sequences.values() if r.seconds is not None]
        if not timed:
            return None
        seconds = sum(s for _, s in timed)
        return sum(n for n, _ in timed) / seconds if seconds > 0 else math.inf


def _read_times(path: Path) -> np.ndarray:
    values = []
    for i, line in enumerate(path.read_text().splitlines()):
        if not line.strip():
            continue
        try:
            values.append(float(line.split()[0].rstrip(",")))
        except ValueError:
            raise DatasetError(f"not a number of seconds: {line.strip()!r}", path, i + 1) from None
    return np.asarray(values, dtype=np.float64)


def _tracker_folders(results_dir: Path) -> dict[str, Path]:
    if any(p.suffix == ".txt" and not p.stem.endswith("_time") for p in results_dir.iterdir()):
        return {results_dir.name: results_dir}
    return {p.name: p for p in sorted(results_dir.iterdir()) if p.is_dir()}


def score_tracker(
    name: str,
    folder: Path,
    sequences: Iterable[Sequence],
    *,
    one_based: bool = True,
    truncate: bool = False,
) -> TrackerResult:
    """Score one tracker's result folder against the sequences' ground truth.

    Parameters
    ----------
    name : str
        Tracker name for the report.
    folder : Path
        Holds ``<seq>.txt`` (and optionally ``<seq>_time.txt``).
    sequences : iterable of Sequence
        Ground truth.
    one_based : bool
        Coordinate origin of the result files (OTB format: 1-based).
    truncate : bool
        Accept results longer than the sequence and keep their first frames (used with a
        frame limit); otherwise the line count must equal the frame count.

    Returns
    -------
    TrackerResult
        A result file that is missing, malformed or of the wrong length is listed in
        ``missing`` with the reason; the other sequences are still scored.
    """
    result = TrackerResult(name)
    for seq in sequences:
        path = folder / f"{seq.name}.txt"
        if not path.is_file():
            result.missing[seq.name] = f"no result file {path}"
            continue
        try:
            boxes = read_annotation(path, one_based=one_based)
        except DatasetError as exc:
            result.missing[seq.name] = str(exc)
            continue
        n = len(seq)
        if boxes.shape[0] != n and not (truncate and boxes.shape[0] > n):
            result.missing[seq.name] = (
                f"{path} has {boxes.shape[0]} boxes but sequence {seq.name} has {n} frames"
            )
            continue
        seconds = None
        time_path = folder / f"{seq.name}_time.txt"
        if time_path.is_file():
            times = _read_times(time_path)
            if times.shape[0] >= n:
                seconds = float(times[:n].sum())
        result.sequences[seq.name] = SequenceResult(
            score_sequence(boxes[:n], seq.ground_truth), n, seconds
        )
    return result


def evaluate(
    results_dir: os.PathLike | str,
    sequences: list[Sequence],
    *,
    trackers: Iterable[str] | None = None,
    one_based: bool = True,
    truncate: bool = False,
) -> list[TrackerResult]:
    """Score every tracker folder found under ``results_dir``.

    Parameters
    ----------
    results_dir : path-like
        ``RESULTS/<tracker>/<seq>.txt``, or one tracker's ``<seq>.txt`` files, or a folder
        holding ``results/`` (a bench ``OUT``), which is then read instead.
    sequences : list of Sequence
    trackers : iterable of str, optional
        Score only these tracker folders (in this order).
    one_based, truncate
        See :func:`score_tracker`.

    Raises
    ------
    DatasetError
        If the folder does not exist, holds no tracker results, or a requested tracker
        has no folder.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise DatasetError("results folder not found", root)
    if (root / "results").is_dir():
        root = root / "results"
    folders = _tracker_folders(root)
    if not folders:
        raise DatasetError("no tracker result folders (expected RESULTS/<tracker>/<seq>.txt)", root)
    if trackers is not None:
        wanted = list(trackers)
        absent = [t for t in wanted if t not in folders]
        if absent:
            raise DatasetError(
                f"no results for {', '.join(absent)} (found {', '.join(folders)})", root
            )
        folders = {t: folders[t] for t in wanted}
    return [
        score_tracker(name, folder, sequences, one_based=one_based, truncate=truncate)
        for name, folder in folders.items()
    ]


# --------------------------------------------------------------------------- outputs


def attribute_sets(sequences: Iterable[Sequence]) -> dict[str, list[str]]:
    """Attribute name -> names of the sequences that have it (attributes with none dropped)."""
    out: dict[str, list[str]] = {}
    for seq in sequences:
        for attr, flag in seq.attributes.items():
            out.setdefault(attr, [])
            if flag:
                out[attr].append(seq.name)
    return {k: v for k, v in out.items() if v}


def _ranked(results: list[TrackerResult]) -> list[tuple[TrackerResult, Scores]]:
    scored = [(r, s) for r in results if (s := r.overall()) is not None]
    return sorted(scored, key=lambda rs: (-rs[1].auc, -rs[1].dp, rs[0].name))


def _num(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), 6)


def summary(
    results: list[TrackerResult], sequences: list[Sequence], metadata: dict | None = None
) -> dict:
    """The ``summary.json`` content: ``{**metadata, "trackers": {name: entry}}``.

    ``metadata`` (e.g. ``dataset``, ``darken``, ``version``, ``date``, as ``adtrack bench``
    and ``adtrack score`` write them) is copied to the top level. Each tracker entry:
    ``dp``, ``auc``, ``norm_precision``, ``fps`` (None without timing), ``frames``,
    ``sequences`` (per sequence ``dp``, ``auc``, ``norm_precision``, ``fps``, ``frames``),
    ``attributes`` (per attribute ``dp``, ``auc``, ``sequences`` count), ``missing``
    (sequence -> reason) and ``curves`` (``precision`` at 0..50 px, ``success`` at
    0:0.05:1).
    """
    attrs = attribute_sets(sequences)
    out: dict[str, dict] = {}
    for res in results:
        overall = res.overall()
        entry: dict = {
            "dp": _num(overall.dp) if overall else None,
            "auc": _num(overall.auc) if overall else None,
            "norm_precision": _num(overall.norm_dp) if overall else None,
            "fps": _num(res.fps),
            "frames": sum(r.frames for r in res.sequences.values()),
            "sequences": {
                name: {
                    "dp": _num(r.scores.dp),
                    "auc": _num(r.scores.auc),
                    "norm_precision": _num(r.scores.norm_dp),
                    "fps": _num(r.fps),
                    "frames": r.frames,
                }
                for name, r in res.sequences.items()
            },
            "attributes": {},
            "missing": dict(res.missing),
            "curves": {
                "precision": [_num(v) for v in overall.precision] if overall else None,
                "success": [_num(v) for v in overall.success] if overall else None,
            },
        }
        for attr, names in attrs.items():
            sub = res.overall(names)
            if sub is not None:
                entry["attributes"][attr] = {
                    "dp": _num(sub.dp),
                    "auc": _num(sub.auc),
                    "sequences": sub.sequences,
                }
        out[res.name] = entry
    return {**(metadata or {}), "trackers": out}


def read_summary(path: os.PathLike | str) -> dict[str, dict]:
    """The per-tracker entries of a ``summary.json``: name -> entry.

    Reads the current form (entries under ``"trackers"``, metadata beside them) and the
    earlier flat form (one top-level key per tracker).

    Raises
    ------
    DatasetError
        If the file cannot be read, is not JSON, or holds neither form.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DatasetError(f"cannot read summary ({exc.strerror or exc})", path) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"not a JSON summary ({exc})", path) from None
    if isinstance(data, dict) and isinstance(data.get("trackers"), dict):
        entries = data["trackers"]
    else:
        entries = data
    if not isinstance(entries, dict) or not all(
        isinstance(v, dict) and "dp" in v for v in entries.values()
    ):
        raise DatasetError(
            'not an OPE summary (expected {"trackers": {name: {"dp": ...}}} or '
            '{name: {"dp": ...}})',
            path,
        )
    return entries


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def markdown_table(
    results: list[TrackerResult],
    sequences: list[Sequence],
    title: str,
    skipped: Iterable[Problem] = (),
) -> str:
    """The report as markdown.

    The main table is sorted by AUC (then DP) with the best values in bold; then a
    per-attribute DP / AUC table when the sequences carry attributes, a per-sequence
    DP / AUC table, and the lists of results not scored and of ``skipped`` sequences.
    """
    ranked = _ranked(results)
    lines = [f"# {title}", ""]
    skipped_lines = [f"- {p.where}: {p.message}" for p in skipped]
    if skipped_lines:
        skipped_lines = ["", "Sequences skipped or failed:", "", *skipped_lines]
    if not ranked:
        return "\n".join([*lines, "No tracker has scored sequences.", *skipped_lines, ""])
    best_dp = max(s.dp for _, s in ranked)
    best_auc = max(s.auc for _, s in ranked)
    best_np = max(s.norm_dp for _, s in ranked)

    def bold(text: str, flag: bool) -> str:
        return f"**{text}**" if flag else text

    lines += [
        f"One-pass evaluation on {len(sequences)} sequences "
        f"({sum(len(s) for s in sequences)} frames). DP: precision at 20 px; AUC: area under "
        "the success plot (IoU thresholds 0:0.05:1); NP: normalised precision at 0.2; FPS: "
        "tracking frames per CPU second, one thread.",
        "",
        "| Tracker | DP | AUC | NP | FPS | Sequences |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for res, s in ranked:
        fps = res.fps
        lines.append(
            f"| {res.name} | {bold(_fmt(s.dp), s.dp == best_dp)} | "
            f"{bold(_fmt(s.auc), s.auc == best_auc)} | "
            f"{bold(_fmt(s.norm_dp), s.norm_dp == best_np)} | {_fmt(fps, 1)} | {s.sequences} |"
        )
    missing = [(r.name, seq, why) for r in results for seq, why in r.missing.items()]
    attrs = attribute_sets(sequences)
    if attrs:
        lines += ["", "Per attribute, DP / AUC (number of sequences in brackets):", ""]
        lines.append(
            "| Tracker | " + " | ".join(f"{a} ({len(n)})" for a, n in attrs.items()) + " |"
        )
        lines.append("|---|" + "---:|" * len(attrs))
        for res, _ in ranked:
            cells = []
            for names in attrs.values():
                sub = res.overall(names)
                cells.append("—" if sub is None else f"{sub.dp:.3f} / {sub.auc:.3f}")
            lines.append(f"| {res.name} | " + " | ".join(cells) + " |")
    lines += ["", "Per sequence, DP / AUC:", ""]
    lines.append("| Sequence | Frames | " + " | ".join(r.name for r, _ in ranked) + " |")
    lines.append("|---|---:|" + "---:|" * len(ranked))
    for seq in sequences:
        cells = []
        for res, _ in ranked:
            r = res.sequences.get(seq.name)
            cells.append("—" if r is None else f"{r.scores.dp:.3f} / {r.scores.auc:.3f}")
        lines.append(f"| {seq.name} | {len(seq)} | " + " | ".join(cells) + " |")
    if missing:
        lines += ["", "Not scored:", ""]
        lines += [f"- {name} on {seq}: {why}" for name, seq, why in missing]
    lines += skipped_lines
    return "\n".join(lines) + "\n"


_STYLES = ("-", "--", "-.", ":")


def plot_curves(
    results: list[TrackerResult],
    path_precision: Path,
    path_success: Path,
    *,
    title: str,
    names: Iterable[str] | None = None,
) -> bool:
    """Draw the precision and success plots of OPE in the style of the OTB/UAV papers.

    Legends list trackers best first with their score in brackets (DP at 20 px for
    precision, AUC for success). Returns False (drawing nothing) when no tracker has a
    scored sequence among ``names``.
    """
    names = None if names is None else list(names)
    curves = [(r.name, r.overall(names)) for r in results]
    curves = [(n, s) for n, s in curves if s is not None]
    if not curves:
        return False
    colours = [f"C{i % 10}" for i in range(len(curves))]
    specs = (
        (
            path_precision,
            "Precision",
            CENTER_THRESHOLDS,
            "Location error threshold (pixels)",
            "Precision",
            lambda s: s.dp,
            lambda s: s.precision,
            "lower right",
        ),
        (
            path_success,
            "Success",
            OVERLAP_THRESHOLDS,
            "Overlap threshold",
            "Success rate",
            lambda s: s.auc,
            lambda s: s.success,
            "lower left",
        ),
    )
    for path, kind, x, xlabel, ylabel, score, curve, loc in specs:
        fig = Figure(figsize=(5.0, 4.2), dpi=150)
        ax = fig.add_subplot()
        order = sorted(range(len(curves)), key=lambda i: -score(curves[i][1]))
        for rank, i in enumerate(order):
            name, s = curves[i]
            ax.plot(
                x,
                curve(s),
                color=colours[i],
                linestyle=_STYLES[rank // 10 % 4],
                linewidth=2.0,
                label=f"{name} [{score(s):.3f}]",
            )
        ax.set(xlim=(x[0], x[-1]), ylim=(0.0, 1.0), xlabel=xlabel, ylabel=ylabel)
        ax.set_title(f"{kind} plots of OPE on {title}", fontsize=10)
        ax.grid(True, linestyle=":", linewidth=0.6)
        # matplotlib's stubs take loc as a Literal; the specs above hold two of its values.
        ax.legend(loc=loc, fontsize=8, framealpha=0.9)  # type: ignore[call-overload]
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    return True


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def write_report(
    results: list[TrackerResult],
    sequences: list[Sequence],
    out: os.PathLike | str,
    title: str,
    skipped: Iterable[Problem] = (),
    *,
    metadata: dict | None = None,
) -> dict[str, Path]:
    """Write the OPE report: summary, table and plots.

    ``summary.json``, ``results.md``, ``precision.png``, ``success.png`` and, when the sequences
    carry attributes, ``attributes/{precision,success}_<ATTR>.png``. ``skipped`` (sequences that
    could not be loaded or tracked) is listed in the table; ``metadata`` goes to the top level of
    ``summary.json`` (see :func:`summary`).

    Returns
    -------
    dict of str to Path
        What was written, by kind.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    data = summary(results, sequences, metadata)
    atomic_write(out / "summary.json", json.dumps(data, indent=2) + "\n")
    written["summary"] = out / "summary.json"
    (out / "results.md").write_text(markdown_table(results, sequences, title, skipped))
    written["table"] = out / "results.md"
    if plot_curves(results, out / "precision.png", out / "success.png", title=title):
        written["precision"], written["success"] = out / "precision.png", out / "success.png"
    for attr, names in attribute_sets(sequences).items():
        prec = out / "attributes" / f"precision_{_safe(attr)}.png"
        succ = out / "attributes" / f"success_{_safe(attr)}.png"
        if plot_curves(results, prec, succ, title=f"{title}: {attr} ({len(names)})", names=names):
            written[f"precision_{attr}"], written[f"success_{attr}"] = prec, succ
    return written
