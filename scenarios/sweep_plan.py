"""The plan of a sweep: its spec (``--seeds``, ``--trackers``) and the runs it makes.

:class:`SweepSpec` is what ``adtrack sweep`` was asked; :func:`plan` loads each scenario
once with the sweep's overrides (so a bad file fails before any run) and expands the spec
into :class:`RunTask` values, one per (scenario, tracker, seed), that workers run
(:mod:`scenarios.sweep_workers`). Everything is re-exported by :mod:`scenarios.sweep`.
"""

from __future__ import annotations

import collections
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adtrack.errors import InvalidValue
from adtrack.fields import check_fields, invalid, required, spec
from adtrack.interface import check_spec
from envs.controller import check_controller_spec

#: Most seeds one ``--seeds`` value may give.
MAX_SEEDS = 100_000


# ----------------------------------------------------------------------------- parsing


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``0-99`` (inclusive range), ``0,3,7`` or a mix (``0-4,10``), in the given order.

    Raises
    ------
    ValueError
        Naming the item that is not a seed (an integer >= 0) or a range ``A-B``
        with ``A <= B``, a repeated seed, or too many seeds.
    """
    seeds: list[int] = []
    for item in text.split(","):
        item = item.strip()
        low, dash, high = item.partition("-")
        try:
            first = int(low)
            last = int(high) if dash else first
        except ValueError:
            raise InvalidValue(f"seeds: {item!r} in {text!r} is neither a seed (an integer >= 0) "
                             f"nor a range A-B; e.g. 0-99, 0,3,7 or 0-4,10") from None
        if last < first:
            raise InvalidValue(f"seeds: range {item!r} runs backwards ({first} > {last})")
        if len(seeds) + last - first + 1 > MAX_SEEDS:
            raise InvalidValue(f"seeds: {text!r} gives more than {MAX_SEEDS} seeds")
        seeds.extend(range(first, last + 1))
    repeated = sorted({s for s, n in collections.Counter(seeds).items() if n > 1})
    if repeated:
        raise InvalidValue(f"seeds: {text!r} repeats seed {', '.join(map(str, repeated[:5]))}")
    return tuple(seeds)


def parse_trackers(text: str) -> tuple[str, ...]:
    """Tracker specs from ``adtrack,bacf,examples.my_tracker:make``.

    Each is a spec of :mod:`adtrack.interface` (preset, adapter, ``module:factory`` or
    plugin name); it stays a string, resolved in the worker that runs it.

    Raises
    ------
    ValueError
        Naming an unknown, malformed or repeated spec (the message lists the names).
    """
    names = tuple(name.strip() for name in text.split(","))
    for name in names:
        try:
            check_spec(name)
        except ValueError as exc:
            raise InvalidValue(f"trackers: {exc} (in {text!r})") from None
    if len(set(names)) != len(names):
        raise InvalidValue(f"trackers: {text!r} names a tracker twice")
    return names


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep (the command line of ``adtrack sweep``).

    ``controller``'s spec string is what the store's settings and the report record.
    """

    scenarios: tuple[str, ...] = required("Built-in scenario names or .yaml paths (the name is "
                                          "the file's stem), each once.", min_items=1)
    seeds: tuple[int, ...] = required("Episode seeds, each once.", low=0, min_items=1)
    trackers: tuple[str, ...] = spec(("adtrack",), "Tracker specs (parse_trackers), each "
                                                   "once.", min_items=1)
    controller: str = spec("ibvs", "ibvs, oracle or policy:PATH "
                                   "(envs.controller.check_controller_spec).")
    resolution: tuple[int, int] | None = spec(None, "Camera (width, height); null: each "
                                                    "scenario's.", unit="px", low=1)
    duration_s: float | None = spec(None, "Simulated time of every run; null: each "
                                          "scenario's.", unit="s", low=0.0, low_open=True)

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("scenarios", "seeds", "trackers"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                invalid(self, name, "a list that does not repeat a value")
        parse_trackers(",".join(self.trackers))
        check_controller_spec(self.controller)


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep, as sent to a worker (picklable, self-contained).

    ``scenario_text`` carries a scenario file's YAML (None for a built-in name) so
    that workers on other machines need not see the file.
    """

    scenario: str
    scenario_file: str
    scenario_text: str | None
    tracker: str
    controller: str
    seed: int
    resolution: tuple[int, int] | None
    duration_s: float | None
    scratch: str | None = None

    def describe(self) -> dict[str, Any]:
        """The run's identity and settings, as written into its result record."""
        return {"scenario": self.scenario, "scenario_file": self.scenario_file,
                "tracker": self.tracker, "controller": self.controller, "seed": self.seed,
                "resolution": None if self.resolution is None else list(self.resolution),
                "duration_s": self.duration_s}


#: Scenario sections that do not change a run (its text and its regression expectations):
#: editing them keeps a sweep directory's results valid.
NOT_RUN_KEYS = ("description", "regression")


@dataclass(frozen=True)
class _PlannedScenario:
    name: str
    source: str
    text: str | None
    fingerprint: str
    legacy_fingerprint: str


def _digest(content: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def _plan_scenario(source: str, spec: SweepSpec) -> _PlannedScenario:
    """Load and validate a scenario with the sweep's overrides (errors name file and key)."""
    from scenarios.runner import RunOptions, configured_scenario
    from scenarios.schema import load_scenario

    scenario = load_scenario(source)
    configured_scenario(RunOptions(scenario=source, controller=spec.controller,
                                   resolution=spec.resolution, duration_s=spec.duration_s))
    text = None
    if Path(source).suffix in (".yaml", ".yml"):
        text = Path(source).read_text(encoding="utf-8")
    content = scenario.to_dict()
    run_content = {key: value for key, value in content.items() if key not in NOT_RUN_KEYS}
    return _PlannedScenario(scenario.name, source, text, _digest(run_content), _digest(content))


def plan(spec: SweepSpec, scratch: Path | None = None
         ) -> tuple[list[RunTask], dict[str, Any]]:
    """The runs of a sweep, seed-major (an early stop leaves every cell some seeds).

    Returns the tasks and the settings that every invocation on the same ``OUT``
    must share (:meth:`scenarios.sweep_store.SweepStore.prepare`). A scenario's
    fingerprint covers what changes its runs (not its ``description`` or
    ``regression`` sections); ``legacy_scenarios`` holds the whole-file fingerprints
    that directories swept before that distinction recorded.

    Raises
    ------
    ValueError, FileNotFoundError
        For a bad scenario (file, key and value named) or two scenarios of one name.
    """
    scenarios = [_plan_scenario(source, spec) for source in spec.scenarios]
    names = collections.Counter(s.name for s in scenarios)
    twice = [name for name, n in names.items() if n > 1]
    if twice:
        raise InvalidValue(f"scenarios: two scenarios are named {twice[0]!r} (a file's name is "
                         f"its stem): rename one")
    tasks = [RunTask(scenario=s.name, scenario_file=s.source, scenario_text=s.text,
                     tracker=tracker, controller=spec.controller, seed=seed,
                     resolution=spec.resolution, duration_s=spec.duration_s,
                     scratch=None if scratch is None else str(scratch))
             for seed in spec.seeds for s in scenarios for tracker in spec.trackers]
    settings = {"controller": spec.controller,
                "resolution": None if spec.resolution is None else list(spec.resolution),
                "duration_s": spec.duration_s,
                "scenarios": {s.name: s.fingerprint for s in scenarios},
                "legacy_scenarios": {s.name: s.legacy_fingerprint for s in scenarios}}
    return tasks, settings



__all__ = ["MAX_SEEDS", "RunTask", "SweepSpec", "parse_seeds", "parse_trackers", "plan"]
