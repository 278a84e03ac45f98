"""The tracking-loss regression suite: cases from the scenario files, checks, reports, baselines.

Each built-in scenario's ``regression`` section (:class:`scenarios.schema.RegressionSection`)
gives the reduced camera resolution and duration the suite runs it at, its seeds,
and one expectation per tracker. A *case* is one (scenario, tracker, seed): a
closed-loop run (IBVS controller, :func:`scenarios.runner.run`) whose
``metrics.json`` values are checked against the expectation's bounds
(:func:`check`). ``tests/test_regression.py`` runs every case under the pytest
marker ``regression``; a failing case's report (:func:`failure_report`) names the
scenario, tracker, seed, the failed bounds with measured and required values and
the frame and time of the loss, and points to the saved artifacts
(:func:`save_artifacts`: ``frames.csv``, ``metrics.json``, ``scenario.yaml`` and
PNG frames around the losses from :class:`scenarios.artifacts.FrameKeeper`).

Thresholds come from measured runs with a margin (:func:`propose`): a lower bound
is the lowest measured value over the seeds minus the margin, rounded down; an
upper bound the highest plus the margin, rounded up. Margins: :data:`LOCK_MARGIN`
for lock fractions (rounded to 0.01), :data:`LOSS_MARGIN_S` for loss and recovery
durations (rounded to 0.1 s). Runs are deterministic given the seed, so on one
platform they measure the same values every time; the margins absorb the float
differences between platforms and library builds. Re-baseline with
``python -m scenarios.regression --baseline [SCENARIO ...]``, which runs the cases
and prints every scenario's ``regression`` section with the proposed thresholds,
each commented with the measured value and the margin, and a table for
``docs/regression.md``.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from scenarios.artifacts import FrameKeeper
from scenarios.runner import RunOptions, run
from scenarios.schema import (
    ExpectationSection,
    OcclusionSection,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_names,
)

#: Margin of lock-fraction bounds (fraction of frames).
LOCK_MARGIN = 0.05
#: Margin of loss-duration and recovery bounds, seconds.
LOSS_MARGIN_S = 0.5
#: Environment variable naming the directory failure artifacts go to.
ARTIFACTS_ENV = "ADTRACK_REGRESSION_ARTIFACTS"
#: Controller of the suite's runs (the closed loop on the tracked box).
CONTROLLER = "ibvs"
#: Tolerance of duration comparisons (durations are frame counts times the period), seconds.
_EPS_S = 1e-9


@dataclass(frozen=True)
class Case:
    """One regression run: a scenario (built-in name or file path), a tracker preset, a seed."""

    scenario: str
    tracker: str
    seed: int

    @property
    def id(self) -> str:
        """``<scenario name>-<tracker>-seed<N>`` (pytest id and artifact directory name)."""
        return f"{Path(self.scenario).stem}-{self.tracker}-seed{self.seed}"


def cases(names: Sequence[str] | None = None) -> list[Case]:
    """The cases of the named scenarios (default: every built-in), in file and seed order."""
    out = []
    for name in scenario_names() if names is None else names:
        section = load_scenario(name).regression
        out += [Case(name, e.tracker, seed) for e in section.expect for seed in section.seeds]
    return out


def expectation_of(scenario: Scenario, tracker: str) -> ExpectationSection:
    """The scenario's expectation for ``tracker`` (KeyError naming the file when none)."""
    for expectation in scenario.regression.expect:
        if expectation.tracker == tracker:
            return expectation
    raise KeyError(f"{scenario.source}: regression.expect has no entry for tracker {tracker!r}")


# ----------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class Check:
    """One bound of an expectation against a run.

    Attributes
    ----------
    name : str
        The bound's key (``min_lock_fraction``, ``occlusion.flagged``, ...).
    required, measured : str
        The bound (``>= 0.80``) and the run's value (``0.734``), as text.
    passed : bool
    loss : dict or None
        The loss episode concerned (``metrics.json`` ``loss_episodes`` entry), if any.
    """

    name: str
    required: str
    measured: str
    passed: bool
    loss: dict[str, Any] | None = None


def occlusions(metrics: dict[str, Any], section: OcclusionSection) -> list[dict[str, Any]]:
    """The run's losses with the target hidden for at least ``section.min_hidden_s``."""
    return [e for e in metrics["loss_episodes"]
            if e["hidden_s"] >= section.min_hidden_s - _EPS_S]


def longest_loss(metrics: dict[str, Any]) -> dict[str, Any] | None:
    """The longest loss episode of the run (the first of equal ones), None if never lost."""
    episodes = metrics["loss_episodes"]
    return max(episodes, key=lambda e: e["duration_s"]) if episodes else None


def check(expectation: ExpectationSection, metrics: dict[str, Any]) -> list[Check]:
    """Every bound of the expectation checked against a run's ``metrics.json`` values."""
    out: list[Check] = []
    lock = metrics["lock_fraction"]
    loss = metrics["longest_loss_s"]
    longest = longest_loss(metrics)
    if expectation.min_lock_fraction is not None:
        out.append(Check("min_lock_fraction", f">= {expectation.min_lock_fraction:.2f}",
                         f"{lock:.3f}", lock >= expectation.min_lock_fraction, longest))
    if expectation.max_lock_fraction is not None:
        out.append(Check("max_lock_fraction", f"<= {expectation.max_lock_fraction:.2f}",
                         f"{lock:.3f}", lock <= expectation.max_lock_fraction, longest))
    if expectation.max_longest_loss_s is not None:
        out.append(Check("max_longest_loss_s", f"<= {expectation.max_longest_loss_s:.2f} s",
                         f"{loss:.2f} s", loss <= expectation.max_longest_loss_s + _EPS_S,
                         longest))
    if expectation.min_longest_loss_s is not None:
        out.append(Check("min_longest_loss_s", f">= {expectation.min_longest_loss_s:.2f} s",
                         f"{loss:.2f} s", loss >= expectation.min_longest_loss_s - _EPS_S,
                         longest))
    if expectation.occlusion is not None:
        out += _occlusion_checks(expectation.occlusion, metrics)
    return out


def _occlusion_checks(section: OcclusionSection, metrics: dict[str, Any]) -> list[Check]:
    found = occlusions(metrics, section)
    hidden = f"a loss with the target hidden >= {section.min_hidden_s:.2f} s"
    out = [Check("occlusion", f"at least one ({hidden})", f"{len(found)}", bool(found))]
    for episode in found:
        if section.flagged:
            at = episode["flagged_at_s"]
            out.append(Check("occlusion.flagged", "status uncertain or lost during it",
                             "tracking throughout" if at is None else f"flagged at {at:.2f} s",
                             at is not None, episode))
        if section.max_recovery_s is not None:
            recovery = episode["recovery_s"]
            out.append(Check("occlusion.max_recovery_s",
                             f"lock regained <= {section.max_recovery_s:.2f} s after the "
                             f"target is visible again",
                             "never" if recovery is None else f"{recovery:.2f} s",
                             recovery is not None
                             and recovery <= section.max_recovery_s + _EPS_S, episode))
    return out


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class CaseRun:
    """A case's run: its directory, metrics, kept frames and checks."""

    case: Case
    scenario: Scenario
    expectation: ExpectationSection
    directory: Path
    metrics: dict[str, Any]
    keeper: FrameKeeper
    checks: tuple[Check, ...]

    @property
    def failures(self) -> list[Check]:
        """The checks that did not pass."""
        return [c for c in self.checks if not c.passed]


def run_case(case: Case, out: Path) -> CaseRun:
    """Run a case into the run directory ``out`` (no video) and check its expectation."""
    scenario = load_scenario(case.scenario)
    section = scenario.regression
    expectation = expectation_of(scenario, case.tracker)
    keeper = FrameKeeper(1.0 / scenario.camera.fps)
    options = RunOptions(scenario=case.scenario, tracker=case.tracker, controller=CONTROLLER,
                         seed=case.seed, out=out, video=False, resolution=section.resolution,
                         duration_s=section.duration_s, progress=False)
    result = run(options, observers=[keeper])
    return CaseRun(case, scenario, expectation, result.directory, result.metrics, keeper,
                   tuple(check(expectation, result.metrics)))


def artifacts_root(default: Path) -> Path:
    """``$ADTRACK_REGRESSION_ARTIFACTS`` when set, else ``default``."""
    value = os.environ.get(ARTIFACTS_ENV)
    return Path(value) if value else Path(default)


def save_artifacts(case_run: CaseRun, root: Path) -> tuple[Path, list[Path]]:
    """Copy the run's files and write PNG frames around its losses into ``root/<case id>``.

    An earlier directory of the same case is replaced. Returns the directory and
    the PNG paths.
    """
    destination = Path(root) / case_run.case.id
    if destination.exists():
        shutil.rmtree(destination)
    destination.mkdir(parents=True)
    for name in ("frames.csv", "metrics.json", "scenario.yaml"):
        shutil.copy2(case_run.directory / name, destination / name)
    case = case_run.case
    pngs = case_run.keeper.save(destination, f"{case_run.scenario.name}  {case.tracker}  "
                                             f"seed {case.seed}")
    return destination, pngs


def _loss_text(episode: dict[str, Any] | None) -> str:
    if episode is None:
        return "no loss"
    return (f"loss from frame {episode['start_frame']} (t = {episode['start_s']:.2f} s) "
            f"lasting {episode['duration_s']:.2f} s")


def failure_report(case_run: CaseRun, artifacts: Path, pngs: Sequence[Path]) -> str:
    """What failed: the case, each failed bound (measured vs required), the losses, artifacts."""
    case, section = case_run.case, case_run.scenario.regression
    m = case_run.metrics
    width, height = section.resolution
    lines = [f"regression case {case.id}: scenario {case_run.scenario.name}, tracker "
             f"{case.tracker}, seed {case.seed} (expected outcome: "
             f"{case_run.expectation.outcome}; {width}x{height}, {section.duration_s:g} s, "
             f"{CONTROLLER}; {case_run.scenario.source})"]
    for c in case_run.failures:
        where = f"; {_loss_text(c.loss)}" if c.loss is not None else ""
        lines.append(f"  FAILED {c.name}: measured {c.measured}, required {c.required}{where}")
    episodes = m["loss_episodes"]
    first = episodes[0] if episodes else None
    lines.append(f"  first {_loss_text(first)}; longest {_loss_text(longest_loss(m))}; "
                 f"{len(episodes)} loss(es); lock fraction {m['lock_fraction']:.3f}")
    lines.append(f"  artifacts in {artifacts}: frames.csv, metrics.json, scenario.yaml"
                 + (f", {len(pngs)} PNG frames around the losses (e.g. {pngs[0].name})"
                    if pngs else " (no loss, no frames kept)"))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- baseline


def _floor(value: float, step: float) -> float:
    return round(math.floor(value / step + 1e-6) * step, 6)


def _ceil(value: float, step: float) -> float:
    return round(math.ceil(value / step - 1e-6) * step, 6)


def propose(expectation: ExpectationSection, runs: Sequence[dict[str, Any]]
            ) -> ExpectationSection:
    """The expectation with its bounds re-derived from runs' metrics (module docstring policy).

    Only the bounds the expectation uses are replaced; ``occlusion.flagged`` takes
    the measured value (all occlusions flagged), so a change shows in the output.
    """
    locks = [m["lock_fraction"] for m in runs]
    losses = [m["longest_loss_s"] for m in runs]
    values: dict[str, Any] = {}
    if expectation.min_lock_fraction is not None:
        values["min_lock_fraction"] = max(0.0, _floor(min(locks) - LOCK_MARGIN, 0.01))
    if expectation.max_lock_fraction is not None:
        values["max_lock_fraction"] = min(1.0, _ceil(max(locks) + LOCK_MARGIN, 0.01))
    if expectation.max_longest_loss_s is not None:
        values["max_longest_loss_s"] = _ceil(max(losses) + LOSS_MARGIN_S, 0.1)
    if expectation.min_longest_loss_s is not None:
        values["min_longest_loss_s"] = max(0.0, _floor(min(losses) - LOSS_MARGIN_S, 0.1))
    section = expectation.occlusion
    if section is not None:
        found = [e for m in runs for e in occlusions(m, section)]
        changes: dict[str, Any] = {"flagged": bool(found) and all(e["flagged"] for e in found)}
        if section.max_recovery_s is not None:
            recoveries = [e["recovery_s"] for e in found]
            if found and None not in recoveries:
                changes["max_recovery_s"] = _ceil(max(recoveries) + LOSS_MARGIN_S, 0.1)
        values["occlusion"] = replace(section, **changes)
    return replace(expectation, **values)


def _measured(name: str, runs: Sequence[dict[str, Any]], seeds: Sequence[int]) -> str:
    """``measured 0.512 (seed 0), 0.498 (seed 1)`` for a bound's metric."""
    key = "lock_fraction" if name.endswith("lock_fraction") else "longest_loss_s"
    unit = "" if key == "lock_fraction" else " s"
    return "measured " + ", ".join(f"{m[key]:.3f}{unit} (seed {s})"
                                   for m, s in zip(runs, seeds, strict=True))


def baseline_yaml(scenario: Scenario, proposals: dict[str, ExpectationSection],
                  runs: dict[str, list[dict[str, Any]]]) -> str:
    """The scenario's ``regression`` section with the proposed bounds, commented."""
    section = scenario.regression
    lines = [f"regression:  # baseline: python -m scenarios.regression --baseline "
             f"{scenario.name}",
             f"  resolution: [{section.resolution[0]}, {section.resolution[1]}]",
             f"  duration_s: {section.duration_s:g}",
             f"  seeds: [{', '.join(str(s) for s in section.seeds)}]",
             "  expect:"]
    for tracker, proposal in proposals.items():
        measured = runs[tracker]
        lines += [f"    - tracker: {tracker}", f"      outcome: {proposal.outcome}"]
        for name in ExpectationSection.BOUNDS[proposal.outcome]:
            value = getattr(proposal, name)
            if value is None:
                continue
            if name == "occlusion":
                lines += _occlusion_yaml(value, measured)
                continue
            margin = f"{LOCK_MARGIN:g}" if "lock" in name else f"{LOSS_MARGIN_S:g} s"
            lines.append(f"      {name}: {value:g}  # {_measured(name, measured, section.seeds)}"
                         f"; margin {margin}")
    return "\n".join(lines)


def _occlusion_yaml(section: OcclusionSection, runs: Sequence[dict[str, Any]]) -> list[str]:
    found = [e for m in runs for e in occlusions(m, section)]
    flagged = ", ".join("never" if e["flagged_at_s"] is None else f"{e['flagged_at_s']:.2f} s"
                        for e in found) or "no occlusion"
    lines = ["      occlusion:", f"        min_hidden_s: {section.min_hidden_s:g}",
             f"        flagged: {str(section.flagged).lower()}  # measured flagged at "
             f"{flagged}"]
    if section.max_recovery_s is not None:
        recovered = ", ".join("never" if e["recovery_s"] is None else f"{e['recovery_s']:.2f} s"
                              for e in found) or "no occlusion"
        lines.append(f"        max_recovery_s: {section.max_recovery_s:g}  # measured "
                     f"{recovered}; margin {LOSS_MARGIN_S:g} s")
    return lines


def bounds_text(expectation: ExpectationSection) -> str:
    """The expectation's bounds in one line, e.g. ``min_lock_fraction 0.95; occlusion flagged``."""
    bounds = [f"{name} {getattr(expectation, name):g}" for name in
              ExpectationSection.BOUNDS[expectation.outcome]
              if name != "occlusion" and getattr(expectation, name) is not None]
    occlusion = expectation.occlusion
    if occlusion is not None:
        text = f"occlusion (hidden >= {occlusion.min_hidden_s:g} s)"
        text += " flagged" if occlusion.flagged else ""
        if occlusion.max_recovery_s is not None:
            text += f", recovered <= {occlusion.max_recovery_s:g} s"
        bounds.append(text)
    return "; ".join(bounds)


def baseline_rows(scenario: Scenario, proposals: dict[str, ExpectationSection],
                  runs: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Markdown table rows: scenario, run size, tracker, outcome, seed, lock, loss, thresholds."""
    section = scenario.regression
    size = f"{section.resolution[0]}x{section.resolution[1]}, {section.duration_s:g} s"
    rows = []
    for tracker, proposal in proposals.items():
        for seed, m in zip(section.seeds, runs[tracker], strict=True):
            rows.append(f"| `{scenario.name}` | {size} | `{tracker}` | {proposal.outcome} | "
                        f"{seed} | {m['lock_fraction']:.3f} | {m['longest_loss_s']:.2f} | "
                        f"{bounds_text(proposal)} |")
    return rows


def baseline(names: Sequence[str], out: Path) -> None:
    """Run every case of the named scenarios into ``out``; print proposals and a table."""
    table = ["| scenario | run | tracker | outcome | seed | lock fraction | longest loss (s) | "
             "thresholds |", "|---|---|---|---|---|---|---|---|"]
    for name in names:
        scenario = load_scenario(name)
        runs: dict[str, list[dict[str, Any]]] = {}
        proposals: dict[str, ExpectationSection] = {}
        for expectation in scenario.regression.expect:
            for seed in scenario.regression.seeds:
                case = Case(name, expectation.tracker, seed)
                case_run = run_case(case, out / case.id)
                m = case_run.metrics
                verdict = "passes" if not case_run.failures else \
                    "fails " + ", ".join(c.name for c in case_run.failures)
                print(f"# {case.id}: lock {m['lock_fraction']:.3f}, longest loss "
                      f"{m['longest_loss_s']:.2f} s; the current expectation {verdict}",
                      flush=True)
                runs.setdefault(expectation.tracker, []).append(m)
            proposals[expectation.tracker] = propose(expectation, runs[expectation.tracker])
        if proposals:
            print(f"\n# {scenario.source}\n{baseline_yaml(scenario, proposals, runs)}\n",
                  flush=True)
            table += baseline_rows(scenario, proposals, runs)
    print("\n".join(table))


def _list(names: Sequence[str]) -> None:
    for case in cases(names):
        scenario = load_scenario(case.scenario)
        expectation = expectation_of(scenario, case.tracker)
        section = scenario.regression
        print(f"{case.id}  {section.resolution[0]}x{section.resolution[1]} "
              f"{section.duration_s:g} s  {expectation.outcome}: {bounds_text(expectation)}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m scenarios.regression [--baseline] [--out DIR] [SCENARIO ...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m scenarios.regression",
        description="List the regression cases, or (--baseline) run them and print the "
                    "thresholds they propose (docs/regression.md).")
    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="built-in scenario names or .yaml paths (default: every built-in)")
    parser.add_argument("--baseline", action="store_true",
                        help="run the cases; print each regression section with proposed "
                             "thresholds and the baseline table")
    parser.add_argument("--out", default=None,
                        help="keep the run directories here (default: a temporary directory)")
    args = parser.parse_args(argv)
    known = scenario_names()
    unknown = [n for n in args.scenarios if n not in known and Path(n).suffix not in
               (".yaml", ".yml")]
    if unknown:
        parser.error(f"unknown scenario(s) {', '.join(unknown)}; built-in: {', '.join(known)}")
    names = args.scenarios or known
    try:
        if not args.baseline:
            _list(names)
        elif args.out is not None:
            baseline(names, Path(args.out))
        else:
            with tempfile.TemporaryDirectory(prefix="adtrack-baseline-") as tmp:
                baseline(names, Path(tmp))
    except (FileNotFoundError, ScenarioError) as exc:
        parser.error(str(exc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
