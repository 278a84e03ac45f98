"""NightPursuit envs side by side in worker processes, one compute thread each.

The simulation is CPU bound (render, night camera model, tracker), so parallel envs
go to separate processes. :class:`EnvFactory` is the picklable zero-argument
constructor those processes call: the PyBullet client is created inside the worker,
never inherited. :func:`night_pursuit_vec_env` builds a Stable-Baselines3 ``VecEnv``
(``SubprocVecEnv`` or, in one process, ``DummyVecEnv``) through SB3's own
``make_vec_env``; it needs the optional ``rl`` extra (``pip install -e ".[rl]"``).
The factory also serves gymnasium's ``AsyncVectorEnv([factory] * n, context="spawn")``.

Seeding: sub-env ``i`` starts the episode of seed ``seed + i`` (SB3's rule); after an
episode ends it resets from its own generator, so a run is the same in worker
processes as in one process (``tests/test_rl.py`` checks it).
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium

from adtrack.errors import InvalidType, InvalidValue
from adtrack.fields import check_fields, spec_factory
from adtrack.workers import limit_threads, one_thread_children
from envs import NIGHT_PURSUIT_ID

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

#: Start methods a worker process may be created with (each imports the env afresh).
START_METHODS = ("spawn", "forkserver")


@dataclass(frozen=True)
class EnvFactory:
    """Picklable constructor of one ``adtrack/NightPursuit-v0`` env.

    ``env_kwargs`` travel to the worker by pickle: give the scenario as a name, a path or
    an :class:`envs.loop.LoopConfig` (``LoopConfig.from_scenario``), not as a
    :class:`scenarios.schema.Scenario`.

    Raises
    ------
    TypeError
        When ``env_kwargs`` is not a mapping or one of its values cannot be pickled.
    """

    env_kwargs: Mapping[str, Any] = spec_factory(dict, "Keyword arguments of "
                                                       "envs.night_pursuit.NightPursuitEnv.")

    def __post_init__(self) -> None:
        check_fields(self)
        for name, value in self.env_kwargs.items():
            try:
                pickle.dumps(value)
            except (TypeError, AttributeError, pickle.PicklingError) as error:
                raise InvalidType(
                    f"EnvFactory.env_kwargs[{name!r}] ({type(value).__name__}) cannot be "
                    f"pickled for a worker process ({error}); give a scenario as a name, a "
                    f"path or an envs.loop.LoopConfig") from None
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))

    def __call__(self) -> gymnasium.Env:
        """Build the env in the calling process, after limiting it to one thread."""
        limit_threads()
        return gymnasium.make(NIGHT_PURSUIT_ID, **self.env_kwargs)


def night_pursuit_vec_env(num_envs: int, seed: int, *, processes: bool = True,
                          start_method: str = "spawn", monitor_dir: str | None = None,
                          **env_kwargs: Any) -> VecEnv:
    """A Stable-Baselines3 ``VecEnv`` of ``num_envs`` NightPursuit envs.

    Parameters
    ----------
    num_envs : int
        Number of sub-envs, >= 1.
    seed : int
        Sub-env ``i`` starts the episode of seed ``seed + i`` (its action space is
        seeded the same way), >= 0.
    processes : bool
        One worker process per sub-env (``SubprocVecEnv``, one thread each), or all
        in this process (``DummyVecEnv``).
    start_method : {"spawn", "forkserver"}
        How workers start; both build the simulator afresh inside the worker.
    monitor_dir : str or None
        Folder for SB3's per-env ``Monitor`` CSV files (episode reward, length, time);
        None: episode statistics in ``info["episode"]`` only.
    **env_kwargs
        Keyword arguments of :class:`envs.night_pursuit.NightPursuitEnv`.

    Raises
    ------
    ImportError
        Without Stable-Baselines3 (the ``rl`` extra).
    ValueError
        For a bad ``num_envs``, ``seed`` or ``start_method``.
    """
    try:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    except ImportError as error:
        raise ImportError("night_pursuit_vec_env needs Stable-Baselines3: "
                          "pip install -e \".[rl]\"") from error
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise InvalidValue(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidValue(f"seed must be an integer >= 0, got {seed!r}")
    if start_method not in START_METHODS:
        raise InvalidValue(f"start_method must be one of {START_METHODS}, got {start_method!r}")
    factory = EnvFactory(env_kwargs)
    if not processes:
        return make_vec_env(factory, n_envs=num_envs, seed=seed, monitor_dir=monitor_dir,
                            vec_env_cls=DummyVecEnv)
    with one_thread_children():
        return make_vec_env(factory, n_envs=num_envs, seed=seed, monitor_dir=monitor_dir,
                            vec_env_cls=SubprocVecEnv,
                            vec_env_kwargs={"start_method": start_method})
