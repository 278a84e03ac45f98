"""Train PPO (Stable-Baselines3, CPU) on the night pursuit and compare it with the servo.

Run (needs the ``rl`` extra: ``pip install -e ".[rl]"``)::

    python examples/train_ppo.py --scenario urban_night_car --steps 20000 --envs 2 --out runs/ppo
    # the recipe of docs/envs.md: privileged mode, every shipped scenario, residual on the servo
    python examples/train_ppo.py --scenarios all --envs 8 --steps 300000 --out runs/ppo

What it does, in order:

1. builds ``--envs`` sub-envs in worker processes (SB3's ``SubprocVecEnv``, one thread
   each, :class:`envs.vector.EnvFactory`; ``--in-process``: all in this process, SB3's
   ``DummyVecEnv``), sub-env ``i`` on scenario ``i mod k`` of
   ``--scenarios`` (or ``--scenario``) and seeded ``--seed + i``; ``--mode privileged``
   (default) uses ``adtrack/NightPursuit-v0`` with ``observation_source="model"`` (no
   frame rendered, the track from the fitted tracker-error model), ``--mode full`` the
   rendered frames and the real tracker at ``--resolution``;
2. with ``--residual S`` (default 0.5) the policy outputs corrections of the visual
   servo, ``a = clip(servo + S * a_policy)`` (:class:`envs.controller.ServoResidual`;
   the observation gains the servo's action); ``--residual 0``: the policy flies alone;
   ``--head-init zero`` (default) zeroes the policy's action layer, so the mean
   correction starts at exactly 0 and the untrained policy is the servo (its gradient
   is not zero: the layer learns from the first update);
3. normalises observations and rewards (SB3's ``VecNormalize``; the Discrete status
   is left alone), trains PPO for ``--steps`` env steps (torch on one thread, seeded),
   with ``OUT/monitor`` (episode reward, length, time per sub-env), ``OUT/progress.csv``
   (SB3's CSV log per update), checkpoints in ``OUT/checkpoints`` every
   ``--checkpoints`` part of the run (model and normalisation statistics);
4. saves ``OUT/model.zip``, ``OUT/vecnormalize.pkl``, ``OUT/policy.json`` (what
   :meth:`envs.controller.PolicyController.load` needs) and ``OUT/learning_curve.png``
   (training episode reward per step of the env, with the servo's evaluated mean);
5. evaluates on ``--eval-episodes`` episodes per scenario of seeds never trained on
   (``--seed + 10000 ...``), in the training mode, the policy, the built-in visual servo
   (:class:`envs.controller.ServoController`) and the zero action (hover, the gimbal
   still following the target), all through :func:`envs.controller.run_episode`;
6. prints and writes ``OUT/summary.json``: the mean and standard deviation of the episode
   reward of each over all scenarios (keys ``ppo``, ``servo``, ``zero``) and per scenario
   (``eval``), training steps per second and wall times.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/torch size their thread pools

import argparse
import json
import math
import pickle
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from adtrack.arguments import image_size
from adtrack.errors import InvalidValue
from adtrack.workers import limit_threads, one_thread_children
from envs.controller import PolicyController, ResidualFactory, ServoController, run_episode
from envs.loop import LoopConfig
from envs.vector import EnvFactory
from scenarios.runner import RunOptions, configured_scenario

#: Offset of the evaluation seeds from the training seed (episodes never trained on).
EVAL_SEED_OFFSET = 10_000
#: Smallest image side SB3's NatureCNN (three convolutions) takes, pixels.
MIN_IMAGE_PX = 36
#: Observation keys VecNormalize leaves alone (Discrete: one-hot encoded by SB3).
DISCRETE_KEYS = ("status",)


class ZeroController:
    """The zero action: hold position (the gimbal still follows the target)."""

    def reset(self, env: Any) -> None:
        return None

    def act(self, observation: dict[str, Any], env: Any) -> np.ndarray:
        return np.zeros(env.action_space.shape, np.float32)


class Checkpoints(BaseCallback):
    """Save the model and the VecNormalize statistics every ``every`` env steps; stop
    training (return False) once ``deadline`` (``time.perf_counter``) has passed.
    """

    def __init__(self, folder: Path, every: int, deadline: float = math.inf) -> None:
        super().__init__()
        self.folder, self.every, self.next, self.deadline = folder, every, every, deadline

    def _on_step(self) -> bool:
        if time.perf_counter() > self.deadline:
            return False
        if self.num_timesteps >= self.next:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.model.save(self.folder / f"ppo_{self.num_timesteps}_steps.zip")
            self.model.get_vec_normalize_env().save(
                str(self.folder / f"vecnormalize_{self.num_timesteps}_steps.pkl"))
            self.next += self.every
        return True


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban_night_car",
                        help="built-in scenario name or YAML path (default urban_night_car)")
    parser.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                        help="train on several scenarios (sub-env i on scenario i mod k); "
                             "'all': every shipped scenario (overrides --scenario)")
    parser.add_argument("--mode", choices=("privileged", "full"), default="privileged",
                        help="privileged: tracker-error model, no frames (default); "
                             "full: rendered frames and the real tracker")
    parser.add_argument("--residual", type=float, default=0.5, metavar="S",
                        help="policy corrects the servo by up to S (default 0.5; 0: the "
                             "policy flies alone)")
    parser.add_argument("--steps", type=int, default=20_000,
                        help="env steps to train, over all sub-envs (default 20000)")
    parser.add_argument("--envs", type=int, default=2,
                        help="sub-envs, one worker process each (default 2; 1: no workers)")
    parser.add_argument("--in-process", action="store_true",
                        help="step the --envs sub-envs one after another in this process "
                             "(SB3's DummyVecEnv: one core, no worker processes)")
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"),
                        help="output folder (default runs/ppo)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--resolution", type=image_size, default=(160, 120),
                        metavar="WxH", help="camera resolution (default 160x120)")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="episode length (default: the scenario's)")
    parser.add_argument("--image", action="store_true",
                        help="add the camera frame to the observation (CNN features; "
                             "--mode full only)")
    parser.add_argument("--n-steps", type=int, default=512,
                        help="PPO rollout length per sub-env (default 512)")
    parser.add_argument("--batch-size", type=int, default=256,
                        help="PPO minibatch size (default 256)")
    parser.add_argument("--epochs", type=int, default=10,
                        help="PPO epochs per rollout (default 10)")
    parser.add_argument("--learning-rate", type=float, default=3e-4,
                        help="Adam step size (default 3e-4)")
    parser.add_argument("--head-init", choices=("zero", "random"), default="zero",
                        help="the policy's action layer at the start: zero (the mean "
                             "action 0: the servo, with --residual; default) or SB3's "
                             "random orthogonal init")
    parser.add_argument("--log-std-init", type=float, default=-1.0,
                        help="initial log standard deviation of the actions (default -1)")
    parser.add_argument("--max-minutes", type=float, default=None,
                        help="stop training after this many wall-clock minutes (the steps "
                             "done so far are kept; default: no limit)")
    parser.add_argument("--checkpoints", type=int, default=4,
                        help="checkpoints over the run (default 4)")
    parser.add_argument("--eval-episodes", type=int, default=2,
                        help="evaluation episodes per scenario and policy (default 2; 0: none)")
    args = parser.parse_args(argv)
    for name in ("steps", "envs", "n_steps", "batch_size", "epochs", "checkpoints"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.seed < 0 or args.eval_episodes < 0 or args.residual < 0:
        parser.error("--seed, --eval-episodes and --residual must be >= 0")
    if args.image and args.mode == "privileged":
        parser.error("--image needs --mode full (the privileged mode renders no frame)")
    if args.image and min(args.resolution) < MIN_IMAGE_PX:
        parser.error(f"--image needs at least {MIN_IMAGE_PX} px each way (the CNN of SB3's "
                     f"MultiInputPolicy), got {args.resolution[0]}x{args.resolution[1]}")
    names = args.scenarios or [args.scenario]
    if names == ["all"]:
        from scenarios.schema import list_scenarios

        names = [name for name, _ in list_scenarios()]
    args.scenario_names = names
    args.loop_configs, args.trackers = [], []
    for name in names:
        try:
            scenario = configured_scenario(RunOptions(scenario=name,
                                                      resolution=args.resolution,
                                                      duration_s=args.duration))
        except (ValueError, FileNotFoundError) as error:  # ScenarioError is a ValueError
            parser.error(str(error))
        args.loop_configs.append(LoopConfig.from_scenario(scenario))  # picklable
        args.trackers.append(scenario.tracker.preset)
    return args


def env_kwargs(args: argparse.Namespace, index: int, servo: str = "ibvs") -> dict[str, Any]:
    """Keyword arguments of scenario ``index``'s env."""
    k = index % len(args.loop_configs)
    return {"scenario": args.loop_configs[k], "tracker": args.trackers[k],
            "include_image": args.image, "servo": servo,
            "observation_source": "model" if args.mode == "privileged" else "tracker"}


def make_env(args: argparse.Namespace, index: int, servo: str = "ibvs") -> Any:
    """The env of scenario ``index`` in this process (residual-wrapped when training so)."""
    return ResidualFactory(EnvFactory(env_kwargs(args, index, servo)), args.residual or None)()


def train_env(args: argparse.Namespace, monitor: Path) -> VecNormalize:
    monitor.mkdir(parents=True, exist_ok=True)
    factories = [_MonitorFactory(ResidualFactory(EnvFactory(env_kwargs(args, i)),
                                                 args.residual or None),
                                 str(monitor / f"{i}")) for i in range(args.envs)]
    if args.envs > 1 and not args.in_process:
        with one_thread_children():
            vec = SubprocVecEnv(factories, start_method="spawn")
    else:
        vec = DummyVecEnv(factories)
    vec.seed(args.seed)
    keys = [k for k in vec.observation_space.spaces if k not in DISCRETE_KEYS]
    return VecNormalize(vec, norm_obs=True, norm_reward=True, norm_obs_keys=keys)


class _MonitorFactory:
    """Picklable: the env of ``factory`` under SB3's Monitor writing ``path.monitor.csv``."""

    def __init__(self, factory: Any, path: str) -> None:
        self.factory, self.path = factory, path

    def __call__(self) -> Any:
        return Monitor(SkipUnstartable(self.factory()), self.path)


class SkipUnstartable(gym.Wrapper):
    """Reset again with a fresh episode seed when the world cannot start an episode.

    Some seeds of a scenario place the drone inside an obstacle (e.g. the bridge deck of
    ``pedestrian_street_lamps``): the world raises :class:`adtrack.errors.InvalidValue`.
    Training then draws the next seed of the env's generator (at most ``attempts``
    times); ``skipped`` counts the seeds passed over.
    """

    def __init__(self, env: gym.Env, attempts: int = 10) -> None:
        super().__init__(env)
        self.attempts, self.skipped = attempts, 0

    def reset(self, **kwargs: Any) -> Any:
        for _ in range(self.attempts - 1):
            try:
                return self.env.reset(**kwargs)
            except InvalidValue as error:
                self.skipped += 1
                print(f"skipped an episode the world cannot start: {error}", flush=True)
                kwargs = {**kwargs, "seed": None}  # the env's generator draws the next seed
        return self.env.reset(**kwargs)


def evaluate(args: argparse.Namespace, controllers: dict[str, Any]) -> dict[str, Any]:
    """Episode reward of each controller on the same held-out episodes of each scenario."""
    seeds = [args.seed + EVAL_SEED_OFFSET + j for j in range(args.eval_episodes)]
    results: dict[str, Any] = {"seeds": seeds, "scenarios": {}}
    totals: dict[str, list[float]] = {name: [] for name in controllers}
    for k, name in enumerate(args.scenario_names):
        env = make_env(args, k).unwrapped  # controllers act on the plain env
        row = {}
        try:
            for label, controller in controllers.items():
                rewards = [run_episode(env, controller, seed).reward for seed in seeds]
                totals[label] += rewards
                row[label] = {"mean_reward": float(np.mean(rewards)),
                              "std_reward": float(np.std(rewards)), "rewards": rewards}
        finally:
            env.close()
        results["scenarios"][name] = row
        print(f"{name:>24}: " + "  ".join(f"{label} {row[label]['mean_reward']:7.1f}"
                                           for label in controllers), flush=True)
    for label, values in totals.items():
        results[label] = {"mean_reward": float(np.mean(values)),
                          "std_reward": float(np.std(values))}
    return results


def plot_curve(monitor: Path, out: Path, servo_mean: float | None) -> None:
    """Training episode reward (moving mean over 50 episodes) against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = []
    for path in sorted(monitor.glob("*.monitor.csv")):
        rows = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
        if rows.size:
            episodes.append(rows)
    if not episodes:
        return
    data = np.concatenate(episodes)
    data = data[np.argsort(data[:, 2])]  # by wall time: the order they finished in
    steps = np.cumsum(data[:, 1])
    window = max(1, min(50, len(data) // 5))
    smooth = np.convolve(data[:, 0], np.ones(window) / window, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, data[:, 0], ".", alpha=0.2, label="episode")
    ax.plot(steps[window - 1:], smooth, "-", label=f"mean of {window}")
    if servo_mean is not None:
        ax.axhline(servo_mean, color="k", ls="--", label="servo (held-out eval)")
    ax.set(xlabel="env steps", ylabel="episode reward", title="PPO training")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=90)


def zero_action_head(model: PPO) -> None:
    """Zero the weights and bias of the policy's action layer (mean action 0 everywhere)."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    limit_threads()  # this process too: torch (PPO's updates) and OpenCV on one thread
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    env = train_env(args, out / "monitor")
    try:
        model = PPO("MultiInputPolicy", env, n_steps=args.n_steps,
                    batch_size=args.batch_size, n_epochs=args.epochs,
                    learning_rate=args.learning_rate, seed=args.seed, device="cpu",
                    policy_kwargs={"log_std_init": args.log_std_init}, verbose=0)
        if args.head_init == "zero":
            zero_action_head(model)
        model.set_logger(configure(str(out), ["csv"]))
        every = max(1, args.steps // args.checkpoints)
        learn_start = time.perf_counter()
        cpu_start = time.process_time()
        deadline = math.inf if args.max_minutes is None else learn_start + 60 * args.max_minutes
        model.learn(total_timesteps=args.steps,
                    callback=Checkpoints(out / "checkpoints", every, deadline))
        learn_s = time.perf_counter() - learn_start
        learner_cpu_s = time.process_time() - cpu_start
        model.save(out / "model.zip")
        env.save(str(out / "vecnormalize.pkl"))
    finally:
        env.close()
    (out / "policy.json").write_text(json.dumps(
        {"residual_scale": args.residual or None, "mode": args.mode,
         "scenarios": args.scenario_names}, indent=2) + "\n")
    summary: dict[str, Any] = {
        "scenarios": args.scenario_names, "mode": args.mode, "residual": args.residual,
        "resolution": list(args.resolution), "image": args.image, "envs": args.envs,
        "seed": args.seed, "head_init": args.head_init, "steps": int(model.num_timesteps),
        "train_s": round(learn_s, 2),
        "train_steps_per_s": round(model.num_timesteps / learn_s, 1),
        "learner_process_cpu_s": round(learner_cpu_s, 2),
        "setup_s": round(learn_start - started, 2),
    }
    print(f"trained {model.num_timesteps} steps in {learn_s:.1f} s: "
          f"{model.num_timesteps / learn_s:.1f} steps/s ({args.envs} envs); "
          f"model: {out / 'model.zip'}", flush=True)
    servo_mean = None
    if args.eval_episodes:
        with (out / "vecnormalize.pkl").open("rb") as handle:
            normalize = pickle.load(handle)
        normalize.training = False
        policy = PolicyController(model, normalize, args.residual or None)
        summary["eval"] = evaluate(args, {"ppo": policy, "servo": ServoController("ibvs"),
                                          "zero": ZeroController()})
        servo_mean = summary["eval"]["servo"]["mean_reward"]
        for name in ("ppo", "servo", "zero"):
            result = summary[name] = summary["eval"][name]  # all scenarios together
            print(f"{name:>5}: episode reward {result['mean_reward']:8.2f} "
                  f"+- {result['std_reward']:.2f} over {args.eval_episodes} episodes x "
                  f"{len(args.scenario_names)} scenarios")
    plot_curve(out / "monitor", out / "learning_curve.png", servo_mean)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


if __name__ == "__main__":
    main()
