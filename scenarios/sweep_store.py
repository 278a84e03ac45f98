"""The output directory of a sweep: layout, resume bookkeeping and atomic writes.

Layout of ``OUT`` (see docs/sweeps.md)::

    OUT/sweep.json                                   settings every invocation must share
    OUT/results/<scenario>__<tracker>__seed<N>.json  one record per finished run (ok or failed)
    OUT/runs/<scenario>/<tracker>/seed<N>/           the run directory (metrics.json, frames.csv,
                                                     scenario.yaml) of a run that finished ok
    OUT/results.md, summary.csv, summary.json, plots/  the aggregate (scenarios.sweep_report)

A run counts as done when its result file exists: the file is written last, into
a temporary name that is renamed into place, so it is either absent or complete.
A run directory without its result file is what a sweep killed between the two
writes leaves: it is replaced when the run is repeated. Temporary files and
directories (``.*.tmp``, ``.seed<N>.partial-*``, ``OUT/.scratch``) of a killed
sweep are removed when the next sweep on ``OUT`` starts.
"""

from __future__ import annotations

import fcntl
import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from adtrack.errors import InvalidValue
from adtrack.files import atomic_write

#: Record statuses of a finished run.
OK, FAILED = "ok", "failed"
#: Settings file, result and run directory parents inside ``OUT``.
SETTINGS_FILE = "sweep.json"
RESULTS_DIR = "results"
RUNS_DIR = "runs"
#: Scratch space of local workers (their runs are staged there before the driver saves them).
SCRATCH_DIR = ".scratch"
LOCK_FILE = ".lock"


class SweepStoreError(InvalidValue):
    """An output directory that cannot take this sweep (other settings, another sweep writing)."""


def result_name(scenario: str, tracker: str, seed: int) -> str:
    """File name of a run's result record."""
    return f"{scenario}__{tracker}__seed{seed}.json"


def run_dir_name(scenario: str, tracker: str, seed: int) -> Path:
    """Run directory of a run, relative to ``OUT``."""
    return Path(RUNS_DIR, scenario, tracker, f"seed{seed}")


def read_records(out: Path) -> list[dict[str, Any]]:
    """Every result record in ``OUT/results``, sorted by file name."""
    folder = Path(out) / RESULTS_DIR
    if not folder.is_dir():
        raise FileNotFoundError(f"no sweep results in {out} (missing {folder})")
    records = []
    for path in sorted(folder.glob("*.json")):
        record = _load_record(path)
        if record is not None:
            records.append(record)
    return records


def read_settings(out: Path) -> dict[str, Any] | None:
    """The settings of ``OUT/sweep.json``, or None before the first sweep."""
    path = Path(out) / SETTINGS_FILE
    if not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def _load_record(path: Path) -> dict[str, Any] | None:
    """A result record, or None for a file that is not one (never written by a sweep)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(record, dict) or record.get("status") not in (OK, FAILED):
        return None
    return record


class SweepStore:
    """The output directory of one sweep invocation (see the module docstring).

    Use as a context manager: it holds an exclusive lock on ``OUT/.lock`` so that two
    sweeps never write into the same directory at once.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self._lock: Any = None

    def __enter__(self) -> SweepStore:
        self.out.mkdir(parents=True, exist_ok=True)
        handle = (self.out / LOCK_FILE).open("a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise SweepStoreError(f"another sweep is writing into {self.out} "
                                  f"(it holds {self.out / LOCK_FILE})") from None
        self._lock = handle
        return self

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self.scratch, ignore_errors=True)
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    @property
    def scratch(self) -> Path:
        """Where local workers stage their runs."""
        return self.out / SCRATCH_DIR

    # -- starting

    def prepare(self, settings: Mapping[str, Any]) -> None:
        """Check (or record) the sweep's settings and remove what a killed sweep left.

        ``settings`` holds ``controller``, ``resolution``, ``duration_s`` and
        ``scenarios`` (name -> fingerprint of the scenario as run). They must equal
        those of earlier invocations on ``OUT``; a scenario new to ``OUT`` is added.
        An optional ``legacy_scenarios`` (name -> the fingerprint an older version
        recorded for the same content) is accepted in place of the current one, and
        the record is brought up to date.

        Raises
        ------
        SweepStoreError
            When a setting or a scenario's content differs from the recorded one.
        """
        recorded = read_settings(self.out)
        merged = dict(settings)
        legacy = merged.pop("legacy_scenarios", {})
        if recorded is not None:
            for key, value in merged.items():
                if key != "scenarios" and recorded.get(key) != value:
                    raise SweepStoreError(
                        f"{self.out} holds a sweep with {key} = {recorded.get(key)!r}, this "
                        f"one asks {value!r}: use another --out (or the same {key})")
            scenarios = dict(recorded.get("scenarios", {}))
            for name, fingerprint in settings["scenarios"].items():
                if name in legacy and scenarios.get(name) == legacy[name]:
                    scenarios[name] = fingerprint
                if scenarios.setdefault(name, fingerprint) != fingerprint:
                    raise SweepStoreError(
                        f"scenario {name!r} differs from the one swept into {self.out} (its "
                        f"file changed): use another --out, or rename the scenario file")
            merged["scenarios"] = scenarios
        atomic_write(self.out / SETTINGS_FILE, json.dumps(merged, indent=2) + "\n")
        (self.out / RESULTS_DIR).mkdir(exist_ok=True)
        self._remove_leftovers()

    def _remove_leftovers(self) -> None:
        shutil.rmtree(self.scratch, ignore_errors=True)
        for pattern in (f"{RESULTS_DIR}/.*.tmp", f"{RUNS_DIR}/*/*/.seed*.partial-*"):
            for path in self.out.glob(pattern):
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)

    # -- bookkeeping

    def result_path(self, scenario: str, tracker: str, seed: int) -> Path:
        """Where the result of one (scenario, tracker, seed) run is kept."""
        return self.out / RESULTS_DIR / result_name(scenario, tracker, seed)

    def finished(self, scenario: str, tracker: str, seed: int) -> dict[str, Any] | None:
        """The record of a finished run, or None when it still has to run."""
        path = self.result_path(scenario, tracker, seed)
        return _load_record(path) if path.is_file() else None

    def save(self, record: Mapping[str, Any], files: Mapping[str, bytes]) -> dict[str, Any]:
        """Write a run's directory (``files``, when it has any) and then its result record.

        Returns the record as saved (with ``run_dir`` relative to ``OUT``, or None).
        """
        from scenarios.runner import staged_directory

        scenario, tracker, seed = record["scenario"], record["tracker"], record["seed"]
        relative = run_dir_name(scenario, tracker, seed)
        destination = self.out / relative
        if destination.exists():  # left by a sweep killed before the record was written
            shutil.rmtree(destination)
        saved = {**record, "run_dir": None}
        if files:
            with staged_directory(destination) as (tmp, final):
                for name, data in files.items():
                    (tmp / name).write_bytes(data)
            saved["run_dir"] = str(final[0].relative_to(self.out))
        atomic_write(self.result_path(scenario, tracker, seed),
                     json.dumps(saved, indent=2) + "\n")
        return saved


__all__ = ["FAILED", "OK", "SweepStore", "SweepStoreError", "read_records",
           "read_settings", "result_name", "run_dir_name"]
