"""RL plumbing: SB3's env checker, worker-process vec envs equal to serial envs, the PPO example.

Skipped without Stable-Baselines3 and torch (the ``rl`` extra: ``pip install -e ".[rl]"``).
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_envs_loop import straight_car_config

from envs.controller import PolicyController
from envs.night_pursuit import NightPursuitEnv
from envs.vector import EnvFactory, night_pursuit_vec_env

pytest.importorskip("torch", reason="torch not installed (the rl extra: pip install -e '.[rl]')")
sb3 = pytest.importorskip("stable_baselines3",
                          reason="stable-baselines3 not installed (the rl extra: "
                                 "pip install -e '.[rl]')")
from stable_baselines3.common.env_checker import check_env  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_ppo.py"
SMALL = (64, 48)


@pytest.mark.parametrize("variant", [{"include_image": True}, {"tracker": None}])
def test_sb3_check_env_passes_without_warnings(variant):
    env = NightPursuitEnv(straight_car_config(), resolution=SMALL, **variant)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env)
    finally:
        env.close()


def serial_rollout(kwargs, seed, actions):
    """One env stepped like a VecEnv sub-env: seeded first reset, unseeded auto-resets."""
    env = NightPursuitEnv(**kwargs)
    try:
        obs, _ = env.reset(seed=seed)
        out = [(obs, 0.0, False)]
        for action in actions:
            obs, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            if done:
                obs, _ = env.reset()
            out.append((obs, reward, done))
    finally:
        env.close()
    return out


def test_worker_processes_give_the_serial_trajectories():
    # 0.4 s episodes (10 steps): 14 steps cross one auto-reset per sub-env
    kwargs = {"scenario": replace(straight_car_config(), duration_s=0.4), "resolution": SMALL}
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, (14, 2, 4)).astype(np.float32)
    vec = night_pursuit_vec_env(2, seed=3, processes=True, **kwargs)
    try:
        obs = vec.reset()
        parallel = [(obs, np.zeros(2), np.zeros(2, bool))]
        for action in actions:
            obs, reward, done, _ = vec.step(action)
            parallel.append((obs, reward, done))
    finally:
        vec.close()
    for i in range(2):
        serial = serial_rollout(kwargs, 3 + i, actions[:, i])
        assert [d for _, _, d in serial].count(True) == 1
        for step, ((obs, reward, done), (p_obs, p_reward, p_done)) in enumerate(
                zip(serial, parallel, strict=True)):
            assert done == p_done[i], step
            assert reward == pytest.approx(p_reward[i], abs=1e-6), step  # VecEnv: float32
            for key, value in obs.items():
                assert np.array_equal(value, p_obs[key][i]), (step, key)
    # distinct seeds per sub-env: sub-env 1's seed flown with sub-env 0's actions gives
    # another episode (wind, sensor noise)
    first = serial_rollout(kwargs, 3, actions[:, 0])
    other = serial_rollout(kwargs, 4, actions[:, 0])
    assert any(not np.array_equal(a[key], b[key])
               for (a, _, _), (b, _, _) in zip(first, other, strict=True) for key in a)


def test_factory_and_builder_reject_bad_arguments():
    with pytest.raises(TypeError, match=r"env_kwargs\['reward'\].*cannot be pickled"):
        EnvFactory({"reward": lambda: None})
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        night_pursuit_vec_env(0, seed=0)
    with pytest.raises(ValueError, match="start_method must be one of"):
        night_pursuit_vec_env(1, seed=0, start_method="fork")


def test_ppo_example_trains_saves_and_the_model_loads(tmp_path):
    out = tmp_path / "ppo"
    command = [sys.executable, str(EXAMPLE), "--steps", "256", "--envs", "2", "--n-steps", "64",
               "--epochs", "1", "--resolution", "48x36", "--duration", "1",
               "--eval-episodes", "1", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=180, check=False)
    assert done.returncode == 0, done.stderr
    assert "steps/s" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 256 and summary["envs"] == 2
    for policy in ("ppo", "servo", "zero"):
        # one episode of at most 25 steps, each reward in [-1 - 0.2, 1] (no crash at 1 s)
        assert -30.0 <= summary[policy]["mean_reward"] <= 25.0
    # each sub-env ran 128 steps: its finished 25-step episodes cover all but the last < 25
    for rank in (0, 1):
        with open(out / "monitor" / f"{rank}.monitor.csv", newline="") as f:
            lengths = [int(row["l"]) for row in csv.DictReader(line for line in f
                                                                if not line.startswith("#"))]
        assert all(1 <= n <= 25 for n in lengths) and 128 - 25 < sum(lengths) <= 128

    # the saved policy (residual on the servo, with its normalisation) drives a fresh env
    policy = PolicyController.load(out)
    assert policy.residual_scale == 0.5 and policy.normalize is not None
    env = NightPursuitEnv("urban_night_car", resolution=(48, 36), observation_source="model")
    try:
        obs, _ = env.reset(seed=0)
        action = policy.act(obs, env)
        assert action in env.action_space
        env.step(action)
    finally:
        env.close()
    assert set(policy.model.observation_space.spaces) == {*env.observation_space.spaces, "servo"}
    assert (out / "learning_curve.png").stat().st_size > 0
    assert (out / "progress.csv").exists() and (out / "vecnormalize.pkl").exists()


def test_a_zeroed_action_head_makes_the_untrained_residual_policy_the_servo():
    import importlib.util

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from envs.controller import ServoResidual

    spec = importlib.util.spec_from_file_location("train_ppo_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    train_ppo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_ppo)
    config = replace(straight_car_config(), duration_s=1.0)

    def corrections(zero: bool) -> np.ndarray:
        venv = DummyVecEnv([lambda: ServoResidual(NightPursuitEnv(
            config, resolution=SMALL, observation_source="model"), 0.5)])
        try:
            model = PPO("MultiInputPolicy", venv, n_steps=64, batch_size=64, seed=0,
                        device="cpu")
            if zero:
                train_ppo.zero_action_head(model)
            obs, actions = venv.reset(), []
            for _ in range(5):
                action, _ = model.predict(obs, deterministic=True)
                actions.append(action)
                obs, *_ = venv.step(action)
            return np.array(actions)
        finally:
            venv.close()

    assert not corrections(zero=True).any()  # servo + 0.5 * 0: the servo, every step
    assert np.abs(corrections(zero=False)).max() > 1e-4  # SB3's own init corrects it
