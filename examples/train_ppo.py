"""Train PPO (Stable-Baselines3, CPU) on ``adtrack/NightPursuit-v0`` and compare it with baselines.

Run (needs the ``rl`` extra: ``pip install -e ".[rl]"``)::

    python examples/train_ppo.py --scenario urban_night_car --steps 20000 --envs 2 --out runs/ppo

What it does, in order:

1. builds ``--envs`` sub-envs in worker processes (:func:`envs.vector.night_pursuit_vec_env`:
   SB3's ``SubprocVecEnv``, one thread per worker), sub-env ``i`` seeded ``--seed + i``;
   the camera at ``--resolution`` (reduced for speed); the observation is the tracker
   box, confidence, status and vehicle state (``MultiInputPolicy``), plus the camera
   frame with ``--image`` (SB3 then adds its CNN for that key);
2. trains PPO for ``--steps`` env steps in total (torch on one thread, seeded), with
   SB3's ``Monitor`` files in ``OUT/monitor`` and checkpoints in ``OUT/checkpoints``;
3. saves the model to ``OUT/model.zip``;
4. evaluates it with SB3's ``evaluate_policy`` on ``--eval-episodes`` episodes of seeds not
   used in training, and the two baselines on the same episodes: the built-in visual
   servo (:meth:`envs.night_pursuit.NightPursuitEnv.servo_action`) and the zero action
   (hover, the gimbal still following the target);
5. prints and writes ``OUT/summary.json``: mean and standard deviation of the episode
   reward of each policy, training steps per second and wall times.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy/torch size their thread pools

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from adtrack.arguments import image_size
from adtrack.workers import limit_threads
from envs.loop import LoopConfig
from envs.vector import night_pursuit_vec_env
from scenarios.runner import RunOptions, configured_scenario

#: Offset of the evaluation seeds from the training seed (episodes never trained on).
EVAL_SEED_OFFSET = 10_000
#: Smallest image side SB3's NatureCNN (three convolutions) takes, pixels.
MIN_IMAGE_PX = 36


class ServoBaseline:
    """The env's built-in visual servo as a policy (``evaluate_policy`` calls ``predict``)."""

    def __init__(self, env: VecEnv) -> None:
        self.env = env

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return np.stack(self.env.env_method("servo_action")), state


class ZeroBaseline:
    """The zero action: hold position (the gimbal still follows the target)."""

    def __init__(self, env: VecEnv) -> None:
        self.shape = (env.num_envs, *env.action_space.shape)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return np.zeros(self.shape, np.float32), state


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban_night_car",
                        help="built-in scenario name or YAML path (default urban_night_car)")
    parser.add_argument("--steps", type=int, default=20_000,
                        help="env steps to train, over all sub-envs (default 20000)")
    parser.add_argument("--envs", type=int, default=2,
                        help="sub-envs, one worker process each (default 2; 1: no workers)")
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"),
                        help="output folder (default runs/ppo)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--resolution", type=image_size, default=(160, 120),
                        metavar="WxH", help="camera resolution (default 160x120)")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="episode length (default: the scenario's)")
    parser.add_argument("--image", action="store_true",
                        help="add the camera frame to the observation (CNN features)")
    parser.add_argument("--n-steps", type=int, default=512,
                        help="PPO rollout length per sub-env (default 512)")
    parser.add_argument("--batch-size", type=int, default=64,
                        help="PPO minibatch size (default 64)")
    parser.add_argument("--epochs", type=int, default=10,
                        help="PPO epochs per rollout (default 10)")
    parser.add_argument("--eval-episodes", type=int, default=2,
                        help="evaluation episodes per policy (default 2; 0: none)")
    args = parser.parse_args(argv)
    for name in ("steps", "envs", "n_steps", "batch_size", "epochs"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.seed < 0 or args.eval_episodes < 0:
        parser.error("--seed and --eval-episodes must be >= 0")
    if args.image and min(args.resolution) < MIN_IMAGE_PX:
        parser.error(f"--image needs at least {MIN_IMAGE_PX} px each way (the CNN of SB3's "
                     f"MultiInputPolicy), got {args.resolution[0]}x{args.resolution[1]}")
    try:
        scenario = configured_scenario(RunOptions(scenario=args.scenario,
                                                  resolution=args.resolution,
                                                  duration_s=args.duration))
    except (ValueError, FileNotFoundError) as error:  # ScenarioError is a ValueError
        parser.error(str(error))
    args.loop_config = LoopConfig.from_scenario(scenario)  # picklable, for the workers
    args.tracker = scenario.tracker.preset
    return args


def evaluate(make_policy: Callable[[VecEnv], Any], env_kwargs: dict[str, Any], seed: int,
             episodes: int) -> dict[str, float]:
    """Mean and standard deviation of the episode reward over ``episodes`` episodes.

    The episodes are those of a fresh single env seeded ``seed``: the same for every
    policy evaluated with the same seed.
    """
    env = night_pursuit_vec_env(1, seed, processes=False, **env_kwargs)
    try:
        mean, std = evaluate_policy(make_policy(env), env, n_eval_episodes=episodes,
                                    deterministic=True)
    finally:
        env.close()
    return {"mean_reward": float(mean), "std_reward": float(std)}


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    limit_threads()  # this process too: torch (PPO's updates) and OpenCV on one thread
    env_kwargs = {"scenario": args.loop_config, "tracker": args.tracker,
                  "include_image": args.image}
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    started = time.perf_counter()
    train_env = night_pursuit_vec_env(args.envs, args.seed, processes=args.envs > 1,
                                      monitor_dir=str(out / "monitor"), **env_kwargs)
    try:
        model = PPO("MultiInputPolicy", train_env, n_steps=args.n_steps,
                    batch_size=args.batch_size, n_epochs=args.epochs, seed=args.seed,
                    device="cpu", verbose=0)
        checkpoints = CheckpointCallback(save_freq=max(1, args.steps // (4 * args.envs)),
                                         save_path=str(out / "checkpoints"), name_prefix="ppo")
        learn_start = time.perf_counter()
        model.learn(total_timesteps=args.steps, callback=checkpoints)
        learn_s = time.perf_counter() - learn_start
    finally:
        train_env.close()
    model.save(out / "model.zip")
    summary: dict[str, Any] = {
        "scenario": args.scenario, "resolution": list(args.resolution), "image": args.image,
        "envs": args.envs, "seed": args.seed, "steps": int(model.num_timesteps),
        "train_s": round(learn_s, 2), "train_steps_per_s": round(model.num_timesteps / learn_s, 1),
        "setup_s": round(learn_start - started, 2),
    }
    print(f"trained {model.num_timesteps} steps in {learn_s:.1f} s: "
          f"{model.num_timesteps / learn_s:.1f} steps/s ({args.envs} envs); "
          f"model: {out / 'model.zip'}")

    if args.eval_episodes:
        seed = args.seed + EVAL_SEED_OFFSET
        summary["eval_episodes"] = args.eval_episodes
        summary["eval_seed"] = seed
        policies = {"ppo": lambda _env: model, "servo": ServoBaseline, "zero": ZeroBaseline}
        for name, make_policy in policies.items():
            result = evaluate(make_policy, env_kwargs, seed, args.eval_episodes)
            summary[name] = result
            print(f"{name:>5}: episode reward {result['mean_reward']:8.2f} "
                  f"+- {result['std_reward']:.2f} over {args.eval_episodes} episodes")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


if __name__ == "__main__":
    main()
