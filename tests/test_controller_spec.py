"""``--controller policy:PATH`` of ``adtrack run`` / ``adtrack sweep`` (issue 14).

A tiny residual policy (a few hundred privileged steps of ``examples/train_ppo.py``, its
action bias then set to a known offset so that its corrections are large) flies the
full loop; the run's recorded commands are checked against the servo's command plus
the policy's correction computed here from SB3's model and VecNormalize directly.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from envs.controller import (
    RL_INSTALL,
    MissingExtra,
    PolicyController,
    check_controller_spec,
    controller_label,
)
from envs.night_pursuit import NightPursuitEnv
from scenarios.cli import main as adtrack
from scenarios.runner import RunOptions, configured_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_ppo.py"
#: The env's default action scales: forward, right, down m/s and yaw rate rad/s.
SCALES = np.array([15.0, 5.0, 3.0, 1.5])
#: The action bias given to the tiny policy (normalised action units).
BIAS = np.array([0.6, -0.8, 0.4, 0.5])
SETPOINT = ("sp_forward_mps", "sp_right_mps", "sp_down_mps", "sp_yaw_rate_rad_s")
RUN = ["urban_night_car", "--resolution", "48x36", "--duration", "1"]


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    spec = importlib.util.spec_from_file_location("train_ppo_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    train_ppo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_ppo)
    out = tmp_path_factory.mktemp("policy")
    train_ppo.main(["--steps", "128", "--envs", "2", "--in-process", "--n-steps", "64",
                    "--batch-size", "64", "--epochs", "1", "--resolution", "48x36",
                    "--duration", "1",
                    "--eval-episodes", "0", "--seed", "5", "--out", str(out)])
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")
    with torch.no_grad():
        model.policy.action_net.bias.copy_(torch.as_tensor(BIAS, dtype=torch.float32))
    model.save(out / "model.zip")
    return out


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "frames.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_run_flies_the_servo_plus_the_policy_correction(policy_dir, tmp_path):
    spec = f"policy:{policy_dir}"
    assert adtrack(["run", *RUN, "--controller", spec, "--no-video", "--quiet",
                    "--out", str(tmp_path / "policy")]) == 0
    assert adtrack(["run", *RUN, "--no-video", "--quiet", "--out", str(tmp_path / "ibvs")]) == 0
    rows, servo_rows = _rows(tmp_path / "policy"), _rows(tmp_path / "ibvs")
    metrics = json.loads((tmp_path / "policy" / "metrics.json").read_text())
    assert metrics["run"]["controller"] == spec
    assert len(rows) == len(servo_rows) == 25  # the run's full length: 1 s at 25 Hz

    # the first row is frame 1: the env flown from frame 0 with the servo's command plus
    # 0.5 x the policy's action, then the same on frame 1, computed from SB3 directly
    from stable_baselines3 import PPO

    model = PPO.load(policy_dir / "model.zip", device="cpu")
    with (policy_dir / "vecnormalize.pkl").open("rb") as handle:
        normalize = pickle.load(handle)

    def residual_action(observation: dict, servo: np.ndarray) -> np.ndarray:
        batch = normalize.normalize_obs({**{k: np.asarray(v)[None]
                                            for k, v in observation.items()},
                                         "servo": servo[None]})
        action, _ = model.predict(batch, deterministic=True)
        return np.clip(servo + 0.5 * np.asarray(action).reshape(4), -1.0, 1.0)

    scenario = configured_scenario(RunOptions(scenario="urban_night_car", resolution=(48, 36),
                                              duration_s=1.0))
    env = NightPursuitEnv(scenario, tracker=scenario.tracker.preset, resolution=(48, 36))
    try:
        observation, _ = env.reset(seed=scenario.seed)
        observation, *_ = env.step(residual_action(observation, env.servo_action()))
        servo = env.servo_action()
        expected = residual_action(observation, servo) * SCALES
    finally:
        env.close()
    assert rows[0]["frame"] == "1"
    recorded = np.array([float(rows[0][k]) for k in SETPOINT])
    np.testing.assert_allclose(recorded, expected, atol=1e-5)
    assert np.max(np.abs(recorded - servo * SCALES)) > 1.0  # the correction is there
    # and it was flown: the drone ends elsewhere than under the servo alone
    end = [float(rows[-1][k]) - float(servo_rows[-1][k]) for k in ("drone_x_m", "drone_y_m")]
    assert np.hypot(*end) > 0.1


def test_sweep_records_the_policy_spec(policy_dir, tmp_path):
    spec = f"policy:{policy_dir}"
    out = tmp_path / "sweep"
    assert adtrack(["sweep", "urban_night_car", "--seeds", "3", "--controller", spec,
                    "--resolution", "48x36", "--duration", "0.4", "--workers", "1",
                    "--quiet", "--out", str(out)]) == 0
    assert json.loads((out / "sweep.json").read_text())["controller"] == spec
    record = json.loads(next((out / "results").glob("*.json")).read_text())
    assert record["status"] == "ok" and record["controller"] == spec
    assert record["metrics"]["run"]["controller"] == spec
    assert spec in (out / "results.md").read_text()


def test_controller_specs_and_their_errors(policy_dir, tmp_path, monkeypatch):
    assert check_controller_spec("ibvs") == "ibvs" and check_controller_spec("oracle") == "oracle"
    assert controller_label(f"policy:{policy_dir}") == f"policy-{policy_dir.name}"
    with pytest.raises(ValueError, match=r"one of .*policy:PATH.*got 'servo'"):
        check_controller_spec("servo")
    with pytest.raises(ValueError, match="policy:"):
        check_controller_spec("policy:")
    with pytest.raises(ValueError, match=r"nowhere[/\\]model.zip does not exist"):
        check_controller_spec(f"policy:{tmp_path / 'nowhere'}")
    with pytest.raises(TypeError, match="must be a string"):
        check_controller_spec(3)
    # without Stable-Baselines3: the spec check and the loader name the extra
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "stable_baselines3" else real(name, *a))
    with pytest.raises(MissingExtra, match=r"pip install 'adtrack-testbed\[rl\]'"):
        check_controller_spec(f"policy:{policy_dir}")
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import raises ImportError
    with pytest.raises(ImportError, match=r"adtrack-testbed\[rl\]"):
        PolicyController.load(policy_dir)
    assert "adtrack-testbed[rl]" in RL_INSTALL


def test_cli_reports_a_bad_controller_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        adtrack(["run", "--controller", f"policy:{tmp_path}", "--no-video"])
    assert exit_info.value.code == 2
    assert "model.zip does not exist" in capsys.readouterr().err


def test_evaluate_controllers_pairs_episodes_by_scenario_and_seed():
    spec = importlib.util.spec_from_file_location(
        "evaluate_controllers_example", EXAMPLE.with_name("evaluate_controllers.py"))
    assert spec is not None and spec.loader is not None
    evaluate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(evaluate)

    def record(scenario, controller, seed, reward, lock):
        return {"scenario": scenario, "controller": controller, "seed": seed,
                "reward": reward, "lock_fraction": lock, "first_loss_s": None}

    records = [record("a", "ibvs", 0, 10.0, 0.5), record("a", "ppo", 0, 13.0, 0.6),
               record("a", "ibvs", 1, 20.0, 0.5), record("a", "ppo", 1, 19.0, 0.4),
               record("b", "ibvs", 0, 0.0, 0.1), record("b", "ppo", 0, 5.0, 0.2),
               record("b", "ppo", 1, 99.0, 1.0),  # no servo episode: not paired
               {"scenario": "b", "controller": "ibvs", "seed": 1, "error": "cannot start"}]
    (row,) = evaluate.paired(records)
    # differences 3, -1, 5: mean 7/3, t-interval half width t(0.975, 2) * sd / sqrt(3)
    assert row["controller"] == "ppo" and row["pairs"] == 3
    assert (row["better"], row["worse"]) == (2, 1)
    assert row["mean_reward"] == pytest.approx(37.0 / 3)
    assert row["baseline_mean_reward"] == pytest.approx(10.0)
    half = 4.302652729911275 * np.std([3.0, -1.0, 5.0], ddof=1) / np.sqrt(3)
    assert row["reward_difference"]["mean"] == pytest.approx(7.0 / 3)
    assert row["reward_difference"]["high"] == pytest.approx(7.0 / 3 + half)
    assert row["lock_fraction_difference"]["mean"] == pytest.approx(0.1 / 3)
    assert "| ppo - ibvs | 3 |" in evaluate.markdown(evaluate.table(
        [r for r in records if "error" not in r]), [row])
    # against another run: only the episodes both ran, means and their ratio
    other = [record("a", "ibvs", 0, 40.0, 0.9), record("a", "ibvs", 1, 40.0, 0.9),
             record("a", "ppo", 1, 38.0, 0.8), record("b", "ibvs", 0, 10.0, 0.5),
             record("b", "ibvs", 1, 50.0, 0.5)]  # b ibvs 1 failed in the first run
    text = evaluate.compare(records, other, ("fast", "full"))
    assert "| a | ibvs | 2 | 15.0 | 40.0 | 0.38 |" in text
    assert "| a | ppo | 1 | 19.0 | 38.0 | 0.50 |" in text
    assert "| b | ibvs | 1 | 0.0 | 10.0 | 0.00 |" in text
    assert "| all | ibvs | 3 | 10.0 | 30.0 | 0.33 |" in text


def test_training_skips_an_episode_the_world_cannot_start():
    import gymnasium as gym

    from adtrack.errors import InvalidValue

    spec = importlib.util.spec_from_file_location("train_ppo_example_skip", EXAMPLE)
    assert spec is not None and spec.loader is not None
    train_ppo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_ppo)

    class Blocked(gym.Env):
        """Seed 7 (and the first drawn seed) cannot start; later seeds can."""

        observation_space = gym.spaces.Box(0.0, 1.0, (1,))
        action_space = gym.spaces.Box(-1.0, 1.0, (1,))

        def __init__(self):
            self.calls = []

        def reset(self, *, seed=None, options=None):
            self.calls.append(seed)
            if len(self.calls) <= 2:
                raise InvalidValue("drone start is inside bridge deck")
            return np.zeros(1, np.float32), {}

    env = train_ppo.SkipUnstartable(Blocked(), attempts=3)
    env.reset(seed=7)
    assert env.unwrapped.calls == [7, None, None] and env.skipped == 2
    stuck = train_ppo.SkipUnstartable(Blocked(), attempts=2)
    with pytest.raises(InvalidValue, match="bridge deck"):
        stuck.reset(seed=7)
