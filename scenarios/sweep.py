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

The code sits in three modules, all re-exported here: the spec and the plan
(:mod:`scenarios.sweep_plan`), the runs and their backends (:mod:`scenarios.sweep_workers`),
and this one, the sweep itself (:func:`run_sweep`) and its command line.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

import adtrack
from adtrack.arguments import EXIT_INTERRUPTED, image_size, integer_at_least
from adtrack.errors import InvalidValue
from scenarios.runner import controller_argument
from scenarios.sweep_plan import (
    MAX_SEEDS,
    RunTask,
    SweepSpec,
    parse_seeds,
    parse_trackers,
    plan,
)
from scenarios.sweep_store import FAILED, SweepStore
from scenarios.sweep_workers import (
    RAY_INSTALL,
    RunOutcome,
    SceneProbe,
    SweepError,
    available_cpus,
    execute,
    failed_outcome,
    import_ray,
    pool_outcomes,
    ray_outcomes,
    serial_outcomes,
)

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
        raise InvalidValue(f"workers must be >= 1, got {workers}")
    if use_ray:
        import_ray()  # fail before touching OUT when the extra is missing
    store = SweepStore(Path(out))
    tasks, settings = plan(spec, scratch=None if use_ray else store.scratch)
    with store:
        store.prepare(settings)
        todo = [t for t in tasks if not _finished(store, t, retry_failed)]
        if not use_ray:
            store.scratch.mkdir(exist_ok=True)
        if use_ray:
            outcomes = ray_outcomes(todo, ray_address)
        elif workers == 1 or len(todo) <= 1:
            outcomes = serial_outcomes(todo)
        else:
            outcomes = pool_outcomes(todo, min(workers, len(todo)))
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
        raise InvalidValue(f"must be > 0 seconds, got {text!r}")
    return value


def _sweep_command(args: argparse.Namespace) -> int:
    from scenarios.sweep_report import write_report
    from scenarios.sweep_store import SweepStoreError

    out = Path(args.out)
    if args.report_only:
        if args.scenarios or args.seeds is not None:
            raise InvalidValue("--report-only rebuilds the report from the results in --out: "
                             "give no SCENARIO or --seeds")
        print(f"report in {write_report(out)}")
        return 0
    if not args.scenarios:
        raise InvalidValue("give at least one SCENARIO (a built-in name, see 'adtrack "
                         "scenarios', or a .yaml path)")
    if args.seeds is None:
        raise InvalidValue("--seeds is required, e.g. --seeds 0-99, 0,3,7 or 0-4,10")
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
    parser.add_argument("--controller", type=controller_argument, default="ibvs",
                        help="ibvs (servo on the tracked box), oracle (on the ground truth) "
                             "or policy:PATH (an examples/train_ppo.py output folder; needs "
                             "the rl extra)")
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


__all__ = ["MAX_SEEDS", "RAY_INSTALL", "RunOutcome", "RunTask", "SceneProbe", "SweepError",
           "SweepSpec", "SweepSummary", "available_cpus", "execute", "failed_outcome",
           "parse_seeds", "parse_trackers", "plan", "register", "run_sweep"]
