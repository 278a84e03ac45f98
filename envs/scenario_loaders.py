"""Scenarios by name or path for the env, through loaders that installed packages declare.

The closed loop and the env run a :class:`envs.loop.LoopConfig`. Given a scenario *name
or path* instead, :class:`envs.night_pursuit.NightPursuitEnv` asks the loaders declared
under the entry-point group :data:`LOADER_GROUP`: each is a callable taking the name or
path and returning a :class:`~envs.loop.LoopConfig` or an object with ``loop_config()``.
This project's application layer declares one in ``pyproject.toml``
(``scenarios = "scenarios.schema:load_scenario"``), so ``envs`` never imports
``scenarios``, and another package can serve its own scenario files the same way.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from pathlib import Path

from envs.loop import LoopConfig, loop_config_of

#: Entry-point group of scenario loaders.
LOADER_GROUP = "adtrack.scenario_loaders"


def load_loop_config(source: str | Path) -> LoopConfig:
    """The loop configuration of the scenario named (or stored at) ``source``.

    Loaders are tried in the order of their entry-point names; the first that returns
    wins, and if all of them raise, the first one's error is raised (for this
    project's loader, a :class:`scenarios.schema.ScenarioError` naming the file and key).

    Raises
    ------
    RuntimeError
        When no loader is installed (the distribution's metadata is missing).
    """
    loaders = sorted(entry_points(group=LOADER_GROUP), key=lambda point: point.name)
    if not loaders:
        raise RuntimeError(f"no scenario loader is installed (entry-point group "
                           f"{LOADER_GROUP!r}): install the project (pip install -e .) or "
                           f"pass a LoopConfig")
    first: Exception | None = None
    for point in loaders:
        try:
            return loop_config_of(point.load()(source))
        except Exception as error:  # the next loader may know the source
            first = first or error
    assert first is not None
    raise first
