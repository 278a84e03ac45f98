"""Controllers of :class:`envs.night_pursuit.NightPursuitEnv`: one small interface for all.

A controller maps the env's observation to a normalised action (the env's action
space). The built-in visual servo, its ground-truth oracle and a learned policy all
implement :class:`Controller`, so one evaluation (:func:`run_episode`) compares them
on the same episodes, in the privileged mode or in the full loop::

    class MyController:
        def reset(self, env): ...                      # start of an episode
        def act(self, observation, env): return np.zeros(env.action_space.shape)

Built in:

* :class:`ServoController` -- the env's servo command (``env.servo_action()``): IBVS on
  the tracked box for an env made with ``servo="ibvs"``, the oracle on the ground
  truth with ``servo="oracle"`` (:mod:`envs.servo`, :mod:`envs.loop`);
* :class:`PolicyController` -- a Stable-Baselines3 policy with its observation
  normalisation, optionally as a residual on top of the servo
  (:class:`ServoResidual`: the action is ``clip(servo + scale * policy)``, the design
  trained by ``examples/train_ppo.py``).

``adtrack run --controller`` and ``adtrack sweep --controller`` take a controller spec
(:func:`check_controller_spec`): ``ibvs``, ``oracle`` or ``policy:PATH``, PATH an
``examples/train_ppo.py`` output folder, flown in the full loop by
:class:`ControlledLoop` (a :class:`PolicyController` on the servo's env).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adtrack.errors import InputError, InvalidType, InvalidValue
from envs.loop import CONTROLLERS, LoopStep
from envs.loss import ground_truth_lost

#: IoU at or above which a frame counts as locked (``lock_fraction`` of ``metrics.json``).
LOCK_IOU = 0.3
#: Loss definition of ``first_loss_s`` (as :mod:`scenarios.metrics`): IoU < 0.1 for >= 0.5 s.
LOSS_IOU, LOSS_MIN_S = 0.1, 0.5
#: Prefix of a learned policy's controller spec, ``policy:PATH``.
POLICY_PREFIX = "policy:"
#: What installs Stable-Baselines3, which a ``policy:PATH`` controller needs.
RL_INSTALL = "pip install 'adtrack-testbed[rl]'"


class MissingExtra(InputError, ImportError):
    """An optional dependency (an extra of the package) that this use needs is missing."""


def check_controller_spec(spec: object) -> str:
    """Validate a controller spec: ``"ibvs"``, ``"oracle"`` or ``"policy:PATH"``.

    ``PATH`` is an ``examples/train_ppo.py`` output folder (it holds ``model.zip``);
    the spec is returned unchanged.

    Raises
    ------
    InvalidType
        For a spec that is not a string.
    InvalidValue
        For another name, or a folder without ``model.zip`` (the path named).
    MissingExtra
        For ``policy:PATH`` without Stable-Baselines3 (the ``rl`` extra).
    """
    if not isinstance(spec, str):
        raise InvalidType(f"controller must be a string, got {type(spec).__name__}")
    if spec in CONTROLLERS:
        return spec
    folder = policy_folder(spec)
    if folder is None:
        raise InvalidValue(f"controller must be one of {CONTROLLERS} or {POLICY_PREFIX}PATH "
                           f"(an examples/train_ppo.py output folder), got {spec!r}")
    if not (folder / "model.zip").is_file():
        raise InvalidValue(f"controller {spec!r}: {folder / 'model.zip'} does not exist "
                           f"(PATH must be an examples/train_ppo.py output folder)")
    if importlib.util.find_spec("stable_baselines3") is None:
        raise MissingExtra(f"controller {spec!r} needs Stable-Baselines3, the optional rl "
                           f"extra: {RL_INSTALL}")
    return spec


def policy_folder(spec: str) -> Path | None:
    """The folder of a ``policy:PATH`` spec, None for any other (``ibvs``, ``oracle``)."""
    if not spec.startswith(POLICY_PREFIX) or not spec[len(POLICY_PREFIX):].strip():
        return None
    return Path(spec[len(POLICY_PREFIX):])


def controller_label(spec: str) -> str:
    """A file-name-safe name of a spec: itself, or ``policy-<folder name>`` for a policy."""
    folder = policy_folder(spec)
    return spec if folder is None else f"policy-{folder.resolve().name}"


def servo_action_of(env: Any) -> np.ndarray:
    """The servo's normalised action of a NightPursuitEnv or a wrapper of it, float32."""
    return np.asarray(env.unwrapped.servo_action(), np.float32)


@runtime_checkable
class Controller(Protocol):
    """What :func:`run_episode` drives an env with."""

    def reset(self, env: Any) -> None:
        """Called after ``env.reset`` (start of an episode)."""

    def act(self, observation: dict[str, Any], env: Any) -> np.ndarray:
        """The normalised action for this observation (shape of ``env.action_space``)."""


class ServoController:
    """The env's built-in servo (``servo_action()``), IBVS or oracle as the env was made.

    Parameters
    ----------
    mode : {"ibvs", "oracle"}
        The law expected; :meth:`reset` raises when the env runs the other one.
    """

    def __init__(self, mode: str = "ibvs") -> None:
        if mode not in ("ibvs", "oracle"):
            raise InvalidValue(f"mode must be 'ibvs' or 'oracle', got {mode!r}")
        self.mode = mode

    def reset(self, env: Any) -> None:
        """Check that ``env`` runs the servo this controller names (ValueError if not)."""
        running = env.unwrapped.loop.controller_name
        if running != self.mode:
            raise InvalidValue(f"ServoController({self.mode!r}) on an env whose servo is "
                             f"{running!r}: make the env with servo={self.mode!r}")

    def act(self, observation: dict[str, Any], env: Any) -> np.ndarray:
        """The env's servo action, normalised (``servo_action()``)."""
        return servo_action_of(env)


class ServoResidual(gym.Wrapper):
    """Actions as corrections of the servo: ``a = clip(servo + scale * a_policy, -1, 1)``.

    The observation gains the key ``servo`` (the servo's normalised action for the
    coming step), so the policy sees what it corrects.

    Parameters
    ----------
    env : NightPursuitEnv (or a wrapper of it)
    scale : float
        Size of the largest correction, in normalised action units, > 0.
    """

    def __init__(self, env: gym.Env, scale: float = 0.5) -> None:
        super().__init__(env)
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
            raise InvalidValue(f"ServoResidual.scale must be > 0, got {scale!r}")
        self.scale = float(scale)
        if not isinstance(env.observation_space, spaces.Dict):
            raise InvalidType(f"ServoResidual needs an env with a Dict observation space, got "
                              f"{type(env.observation_space).__name__}")
        shape = env.action_space.shape
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "servo": spaces.Box(-1.0, 1.0, shape, np.float32)})

    def _with_servo(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {**observation, "servo": servo_action_of(self.env)}

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset the wrapped env; the observation gains its ``servo`` action."""
        observation, info = self.env.reset(**kwargs)
        return self._with_servo(observation), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Step with ``servo + scale * action`` clipped to [-1, 1]; observation as reset."""
        servo = servo_action_of(self.env)
        combined = np.clip(servo + self.scale * np.asarray(action, np.float32), -1.0, 1.0)
        observation, reward, terminated, truncated, info = self.env.step(combined)
        return self._with_servo(observation), float(reward), terminated, truncated, info


@dataclass(frozen=True)
class ResidualFactory:
    """Picklable constructor of a :class:`ServoResidual` env (for worker processes).

    Parameters
    ----------
    factory : callable
        Makes the env to wrap (e.g. an :class:`envs.vector.EnvFactory`).
    scale : float or None
        :class:`ServoResidual` scale; None: the env unwrapped.
    """

    factory: Any
    scale: float | None

    def __call__(self) -> gym.Env:
        """A new env from ``factory``, wrapped in :class:`ServoResidual` when scaled."""
        env = self.factory()
        return env if self.scale is None else ServoResidual(env, self.scale)


class PolicyController:
    """A trained Stable-Baselines3 policy as a :class:`Controller`.

    Parameters
    ----------
    model : stable_baselines3 model
        Anything with ``predict(observation, deterministic=True)``.
    normalize : stable_baselines3 VecNormalize or None
        Observation normalisation the policy was trained with (its statistics only).
    residual_scale : float or None
        The policy outputs :class:`ServoResidual` corrections of this scale (None: the
        policy's action is the action).
    """

    def __init__(self, model: Any, normalize: Any = None,
                 residual_scale: float | None = None) -> None:
        self.model = model
        self.normalize = normalize
        self.residual_scale = residual_scale

    @classmethod
    def load(cls, folder: str | Path) -> PolicyController:
        """The policy of an ``examples/train_ppo.py`` output folder.

        The folder holds ``model.zip``, ``vecnormalize.pkl`` when present and ``policy.json`` for
        the residual scale.

        Raises
        ------
        MissingExtra
            Without Stable-Baselines3 (the ``rl`` extra).
        """
        import json

        try:
            from stable_baselines3 import PPO
            from stable_baselines3.common.vec_env import VecNormalize
        except ImportError as error:
            raise MissingExtra(f"a learned policy needs Stable-Baselines3, the optional rl "
                               f"extra: {RL_INSTALL}") from error

        folder = Path(folder)
        model = PPO.load(folder / "model.zip", device="cpu")
        normalize = None
        if (folder / "vecnormalize.pkl").exists():
            import pickle

            with (folder / "vecnormalize.pkl").open("rb") as handle:
                normalize = pickle.load(handle)
            if not isinstance(normalize, VecNormalize):
                raise InvalidValue(f"{folder / 'vecnormalize.pkl'}: not a VecNormalize")
            normalize.training = False
        info = json.loads((folder / "policy.json").read_text()) \
            if (folder / "policy.json").exists() else {}
        return cls(model, normalize, info.get("residual_scale"))

    def reset(self, env: Any) -> None:
        """Nothing to reset: the policy keeps no state between episodes."""
        return None

    def act(self, observation: dict[str, Any], env: Any) -> np.ndarray:
        """The policy's deterministic action for ``observation`` (normalised as trained)."""
        obs = dict(observation)
        servo = servo_action_of(env)
        if self.residual_scale is not None:
            obs["servo"] = servo
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        if self.normalize is not None:
            batch = self.normalize.normalize_obs(batch)
        action, _ = self.model.predict(batch, deterministic=True)
        action = np.asarray(action, np.float32).reshape(env.action_space.shape)
        if self.residual_scale is not None:
            action = np.clip(servo + self.residual_scale * action, -1.0, 1.0)
        return action


class ControlledLoop:
    """A full-loop env's :class:`~envs.loop.PursuitLoop` flown by a :class:`Controller`.

    What ``adtrack run --controller policy:PATH`` steps in place of the servo's loop:
    :meth:`reset` and :meth:`step` return each frame's :class:`~envs.loop.LoopStep`, as
    the loop's own do. At every frame the controller acts on the env's observation and
    the env flies that action over the next frame interval, so the step returned
    carries the controller's command as its ``setpoint`` (and gimbal rates, with
    ``agent_gimbal``): the command in force after the frame, the one ``frames.csv``
    and MAVLink report. The servo still runs; a controller sees its command through
    ``env.servo_action()``.

    Parameters
    ----------
    env : NightPursuitEnv
        The full loop (``observation_source="tracker"``). Only a crash should end a
        run, as with the servo's loop: give the env a ``lost_timeout_s`` of at least
        the run's duration.
    controller : Controller
    """

    def __init__(self, env: Any, controller: Controller) -> None:
        self.env = env
        self.controller = controller
        self._action: np.ndarray | None = None

    @property
    def loop(self) -> Any:
        """The env's :class:`~envs.loop.PursuitLoop` (its tracker, loss detector, ...)."""
        return self.env.unwrapped.loop

    def reset(self, seed: int | None = None) -> LoopStep:
        """Start the episode ``seed``; return frame 0 with the controller's first command."""
        observation, _ = self.env.reset(seed=seed)
        self.controller.reset(self.env)
        return self._commanded(observation)

    def step(self) -> LoopStep:
        """Fly the last command for one frame; return the new frame with the next command."""
        if self._action is None:
            raise RuntimeError("ControlledLoop.step() called before reset()")
        observation, *_ = self.env.step(self._action)
        return self._commanded(observation)

    def _commanded(self, observation: dict[str, Any]) -> LoopStep:
        env = self.env.unwrapped
        self._action = np.asarray(self.controller.act(observation, self.env), np.float32)
        setpoint, gimbal = env.command_of(self._action)
        step: LoopStep = env.last_step
        return replace(step, setpoint=setpoint,
                       gimbal_rates=step.gimbal_rates if gimbal is None else gimbal)


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of a controller.

    Attributes
    ----------
    reward : float
        Episode reward (sum of the env's rewards).
    steps : int
        Env steps.
    lock_fraction : float
        Steps with IoU >= 0.3 (track vs ground truth; 0 without truth) over the
        scenario's frames (an episode that ends early counts its missing frames as
        not locked).
    first_loss_s : float or None
        Time of the first ground-truth loss (IoU < 0.1 for >= 0.5 s), None if none.
    terminated : bool
        Ended by a crash or a loss timeout (not by the time limit).
    """

    reward: float
    steps: int
    lock_fraction: float
    first_loss_s: float | None
    terminated: bool


def run_episode(env: Any, controller: Controller, seed: int) -> EpisodeResult:
    """Run ``controller`` on the env's episode ``seed`` to its end."""
    observation, info = env.reset(seed=seed)
    controller.reset(env)
    total, ious, times = 0.0, [], []
    while True:
        observation, reward, terminated, truncated, info = env.step(
            controller.act(observation, env))
        total += float(reward)
        ious.append(info["iou"] if info["truth_visible"] else math.nan)
        times.append(info["time_s"])
        if terminated or truncated:
            break
    iou = np.array(ious)
    period = 1.0 / float(env.unwrapped.metadata["render_fps"])
    lost = ground_truth_lost(iou, period, LOSS_IOU, LOSS_MIN_S)
    first = float(times[int(np.argmax(lost))]) if lost.any() else None
    return EpisodeResult(reward=total, steps=len(ious),
                         lock_fraction=float(np.sum(np.nan_to_num(iou) >= LOCK_IOU)) /
                         max(len(ious), env.unwrapped.loop.config.frames),
                         first_loss_s=first, terminated=bool(terminated))
