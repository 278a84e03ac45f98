"""Gymnasium environments that close the loop between the night world and the tracker.

Importing this package registers ``adtrack/NightPursuit-v0``
(:class:`envs.night_pursuit.NightPursuitEnv`) and its privileged fast mode
``adtrack/NightPursuitPrivileged-v0`` (``observation_source="model"``). Gymnasium 1.x
no longer loads third-party environments from package entry points (the plugin system of gym
0.23 - gymnasium 0.29 was removed in gymnasium 1.0), so without an explicit
``import envs`` name the module in the id and gymnasium imports it::

    import gymnasium
    env = gymnasium.make("envs:adtrack/NightPursuit-v0", scenario="urban_night_car")

The package also declares :func:`register_envs` under the ``gymnasium.envs``
entry-point group, which older gymnasium versions call at import.
"""

from __future__ import annotations

import gymnasium

#: Id of the night pursuit environment.
NIGHT_PURSUIT_ID = "adtrack/NightPursuit-v0"
#: Id of its privileged fast mode (``observation_source="model"``: no frame is rendered).
NIGHT_PURSUIT_PRIVILEGED_ID = "adtrack/NightPursuitPrivileged-v0"


def register_envs() -> None:
    """Register the environments of this package with gymnasium (idempotent)."""
    if NIGHT_PURSUIT_ID not in gymnasium.registry:
        gymnasium.register(id=NIGHT_PURSUIT_ID, entry_point="envs.night_pursuit:NightPursuitEnv")
    if NIGHT_PURSUIT_PRIVILEGED_ID not in gymnasium.registry:
        gymnasium.register(id=NIGHT_PURSUIT_PRIVILEGED_ID,
                           entry_point="envs.night_pursuit:NightPursuitEnv",
                           kwargs={"observation_source": "model"})


register_envs()

__all__ = ["NIGHT_PURSUIT_ID", "NIGHT_PURSUIT_PRIVILEGED_ID", "register_envs"]
