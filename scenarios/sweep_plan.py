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
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adtrack.errors import InvalidValue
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

    Attributes
    ----------
    scenarios : tuple of str
        Built-in scenario names or ``.yaml`` paths (the name is the file's stem).
    seeds : tuple of int
        Episode seeds, >= 0.
    trackers : tuple of str
        Tracker specs (:func:`parse_trackers`).
    controller : str
        ``"ibvs"``, ``"oracle"`` or ``"policy:PATH"``
        (:func:`envs.controller.check_controller_spec`); the spec string is what the
        store's settings and the report record.
    resolution : (int, int) or None
        Camera ``(width, height)``, pixels (None: each scenario's).
    duration_s : float or None
        Simulated seconds of every run (None: each scenario's).
    """

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    trackers: tuple[str, ...] = ("adtrack",)
    controller: str = "ibvs"
    resolution: tuple[int, int] | None = None
    duration_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("scenarios", "seeds", "trackers"):
            values = getattr(self, name)
            if not values:
                raise InvalidValue(f"SweepSpec.{name} must not be empty")
            if len(set(values)) != len(values):
                raise InvalidValue(f"SweepSpec.{name} must not repeat a value, got {values!r}")
        bad = [s for s in self.seeds if not isinstance(s, int) or isinstance(s, bool) or s < 0]
        if bad:
            raise InvalidValue(f"SweepSpec.seeds must be integers >= 0, got {bad[0]!r}")
        parse_trackers(",".join(self.trackers))
        check_controller_spec(self.controller)
        if self.resolution is not None and (
                len(self.resolution) != 2 or any(int(v) != v or v <= 0
                                                 for v in self.resolution)):
            raise InvalidValue(f"SweepSpec.resolution must be (width, height) > 0 pixels, "
                             f"got {self.resolution!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s)
                                                and self.duration_s > 0):
            raise InvalidValue(f"SweepSpec.duration_s must be > 0 seconds, got {self.duration_s!r}")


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


@dataclass(frozen=True)
class _PlannedScenario:
    name: str
    source: str
    text: str | None
    fingerprint: str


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
    digest = hashlib.sha256(json.dumps(scenario.to_dict(), sort_keys=True).encode()).hexdigest()
    return _PlannedScenario(scenario.name, source, text, digest[:16])


def plan(spec: SweepSpec, scratch: Path | None = None
         ) -> tuple[list[RunTask], dict[str, Any]]:
    """The runs of a sweep, seed-major (an early stop leaves every cell some seeds).

    Returns the tasks and the settings that every invocation on the same ``OUT``
    must share (:meth:`scenarios.sweep_store.SweepStore.prepare`).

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
                "scenarios": {s.name: s.fingerprint for s in scenarios}}
    return tasks, settings



__all__ = ["MAX_SEEDS", "RunTask", "SweepSpec", "parse_seeds", "parse_trackers", "plan"]
