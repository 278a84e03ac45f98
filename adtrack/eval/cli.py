"""``adtrack bench`` and ``adtrack score``: the OPE toolkit on the command line.

``adtrack bench DATASET --trackers adtrack,bacf,cv2_mil --out OUT`` runs the trackers,
writes OTB-format results, ``summary.json``, ``results.md`` and the plots;
``adtrack score RESULTS --dataset DATASET`` scores existing OTB-format result folders
(made by this tool or another) against the dataset's ground truth.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import sys
from pathlib import Path

from adtrack.arguments import EXIT_INTERRUPTED, integer_at_least
from adtrack.errors import InvalidValue
from adtrack.eval.darken import LOWLIGHT_PRESETS, parse_darken, preset_label
from adtrack.eval.datasets import DatasetError, Problem, discover
from adtrack.eval.report import evaluate, read_summary, score_tracker, write_report
from adtrack.eval.runner import RESULTS_DIR, BenchConfig, run_bench, tracker_folder
from adtrack.eval.trackers import available_trackers


def _names(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return names


def _add_dataset_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--sequences",
        type=_names,
        metavar="PATTERNS",
        help="comma-separated sequence names or shell patterns to keep (e.g. 'car*,S1301')",
    )
    parser.add_argument(
        "--max-frames",
        type=integer_at_least(1),
        metavar="N",
        help="use only the first N frames of each sequence",
    )
    parser.add_argument(
        "--seq-config",
        type=Path,
        metavar="FILE",
        help="sub-sequence frame ranges (UAV123 configSeqs.m or JSON)",
    )
    parser.add_argument(
        "--attribute-names",
        type=_names,
        metavar="NAMES",
        help="names of the attribute columns, comma separated (e.g. IV,OCC,LR,FM,VC)",
    )
    parser.add_argument("--title", help="dataset name for the table and plots")


def _print_problems(problems: list[Problem]) -> None:
    for p in problems:
        print(f"warning: {p.where}: {p.message}", file=sys.stderr)


def _bench(args: argparse.Namespace) -> int:
    if args.list_trackers:
        print("\n".join(available_trackers()))
        return 0
    if args.dataset is None:
        raise InvalidValue("bench needs a DATASET folder")
    params, seed = parse_darken(args.darken) if args.darken else (None, 0)
    config = BenchConfig(
        dataset=args.dataset,
        out=args.out,
        trackers=args.trackers or tuple(available_trackers()),
        workers=args.workers,
        sequences=args.sequences,
        max_frames=args.max_frames,
        darken=params,
        darken_seed=seed,
        seq_config=args.seq_config,
        attribute_names=args.attribute_names,
        cache_dir=args.cache,
        progress=not args.no_progress,
    )
    run = run_bench(config)
    if run.interrupted:
        finished = sum(1 for o in run.outcomes if not o.error)
        print(
            f"adtrack bench: interrupted: {finished} of {run.pending} (tracker, sequence) jobs "
            f"finished now ({run.skipped} done earlier), results kept in {config.results_dir}; "
            "the same command resumes (no report written)",
            file=sys.stderr,
        )
        for o in run.outcomes:
            print(f"  {'failed' if o.error else 'done'}: {o.tracker} on {o.sequence}",
                  file=sys.stderr)
        return EXIT_INTERRUPTED
    results = [
        score_tracker(t, config.results_dir / tracker_folder(t), run.sequences)
        for t in config.trackers
    ]
    title = args.title or config.dataset.resolve().name
    if params is not None:
        title += f" ({preset_label(params)}, seed {seed})"
    metadata = _metadata(config.dataset, run_conditions=config.conditions())
    written = write_report(
        results, run.sequences, config.out, title, run.problems, metadata=metadata
    )
    print(written["table"].read_text())
    print(f"wrote {', '.join(str(p) for p in written.values())}", file=sys.stderr)
    failed = [o for o in run.outcomes if o.error]
    return 1 if failed else 0


def _score(args: argparse.Namespace) -> int:
    scan = discover(
        args.dataset,
        names=args.sequences,
        config=args.seq_config,
        attribute_names=args.attribute_names,
    )
    _print_problems(scan.problems)
    sequences = [s.head(args.max_frames) for s in scan.sequences]
    results = evaluate(
        args.results,
        sequences,
        trackers=args.trackers,
        one_based=not args.zero_based,
        truncate=args.max_frames is not None,
    )
    names = tracker_names(args.results)
    for result in results:
        result.name = names.get(result.name, result.name)
    title = args.title or Path(args.dataset).resolve().name
    metadata = _metadata(args.dataset, run_conditions=None)
    written = write_report(
        results, sequences, args.out or args.results, title, scan.problems, metadata=metadata
    )
    print(written["table"].read_text())
    print(f"wrote {', '.join(str(p) for p in written.values())}", file=sys.stderr)
    if not any(r.sequences for r in results):
        print("adtrack score: error: no result file could be scored:", file=sys.stderr)
        for r in results:
            for seq, why in r.missing.items():
                print(f"  {r.name} on {seq}: {why}", file=sys.stderr)
        return 1
    return 0


def tracker_names(results: Path) -> dict[str, str]:
    """Folder name -> tracker name, from the ``summary.json`` of a bench ``OUT`` folder.

    ``results`` is a bench ``OUT`` (holding ``results/``) or its ``results/`` folder; the
    summary may be in the current or the earlier flat form. A ``module:factory`` tracker
    is stored in a folder without the colon, so this gives its results their real name
    again. Empty when there is no summary, or it cannot be read (then a warning).
    """
    results = Path(results)
    if (results / RESULTS_DIR).is_dir():
        path = results / "summary.json"
    elif results.name == RESULTS_DIR:
        path = results.parent / "summary.json"
    else:
        return {}
    if not path.is_file():
        return {}
    try:
        entries = read_summary(path)
    except DatasetError as exc:
        print(f"warning: {exc}; tracker names are taken from the folders", file=sys.stderr)
        return {}
    return {tracker_folder(name): name for name in entries}


def _metadata(dataset: Path, *, run_conditions: dict | None) -> dict:
    """Top-level ``summary.json`` fields: dataset, low-light setting, version, date."""
    return {
        "dataset": str(Path(dataset).resolve()),
        "darken": None if run_conditions is None else run_conditions["darken"],
        "version": _version(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def _version() -> str | None:
    try:
        return importlib.metadata.version("adtrack-testbed")
    except importlib.metadata.PackageNotFoundError:
        return None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bench`` and ``score`` sub-commands."""
    bench = subparsers.add_parser(
        "bench",
        help="run trackers on a dataset and write the OPE report",
        description=(
            "Run every tracker on every sequence (one-pass evaluation), write OTB-format "
            "results to OUT/results/<tracker>/<seq>.txt (1-based) with per-frame timing, "
            "then OUT/summary.json, OUT/results.md, OUT/precision.png and OUT/success.png. "
            "Sequences already done are skipped, so an interrupted run resumes."
        ),
    )
    bench.add_argument("dataset", type=Path, nargs="?", metavar="DATASET_DIR")
    bench.add_argument(
        "--trackers",
        "--tracker",
        dest="trackers",
        type=_names,
        metavar="SPECS",
        help="comma-separated tracker specs: names (see --list-trackers; default: all of "
        "them), package.module:factory or installed plugins (docs/trackers.md)",
    )
    bench.add_argument("--out", type=Path, default=Path("out/bench"), help="output folder")
    bench.add_argument(
        "--workers",
        type=integer_at_least(0),
        default=1,
        metavar="N",
        help="parallel worker processes, one thread each (0: run in this process)",
    )
    bench.add_argument(
        "--darken",
        metavar="SEED|PRESET[:SEED]",
        help="evaluate on night versions made by the low-light camera model; presets: "
        f"{', '.join(LOWLIGHT_PRESETS)} (a bare SEED uses 'night')",
    )
    bench.add_argument(
        "--cache", type=Path, metavar="DIR", help="cache of night frames (default OUT/cache)"
    )
    bench.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    bench.add_argument(
        "--list-trackers", action="store_true", help="print the available trackers and exit"
    )
    _add_dataset_options(bench)
    bench.set_defaults(func=_bench)

    score = subparsers.add_parser(
        "score",
        help="score existing OTB-format results against a dataset",
        description=(
            "Score RESULTS_DIR/<tracker>/<seq>.txt (OTB format, one x,y,w,h line per frame) "
            "against the dataset's ground truth and write summary.json, results.md and the "
            "plots (into RESULTS_DIR unless --out is given)."
        ),
    )
    score.add_argument("results", type=Path, metavar="RESULTS_DIR")
    score.add_argument("--dataset", type=Path, required=True, metavar="DATASET_DIR")
    score.add_argument("--trackers", type=_names, metavar="NAMES", help="tracker folders to score")
    score.add_argument("--out", type=Path, help="where to write the report")
    score.add_argument(
        "--zero-based", action="store_true", help="result boxes are 0-based (default 1-based)"
    )
    _add_dataset_options(score)
    score.set_defaults(func=_score)
