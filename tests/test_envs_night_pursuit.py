"""NightPursuit-v0: gymnasium's checker without warnings, seeding, episode ends, rendering,
async vectorisation, registration and the servo baseline action.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import warnings
from dataclasses import replace
from importlib.metadata import entry_points

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from test_envs_loop import straight_car_config

import envs
from envs.loop import PursuitLoop
from envs.night_pursuit import NightPursuitEnv

ID = envs.NIGHT_PURSUIT_ID
SMALL = (96, 72)


def make(**kwargs):
    return gymnasium.make(ID, **{"resolution": SMALL, **kwargs})


@pytest.mark.parametrize("variant", [
    {"scenario": "urban_night_car", "tracker": "adtrack"},
    {"tracker": None, "agent_gimbal": True},
])
def test_check_env_passes_without_warnings(variant):
    kwargs = {"scenario": straight_car_config(), **variant}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(render_mode="rgb_array", **kwargs)
        try:
            check_env(env.unwrapped)
        finally:
            env.close()


def rollout(env, seed: int, steps: int):
    actions = np.random.default_rng(7).uniform(-0.3, 0.3, (steps, *env.action_space.shape))
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in actions.astype(np.float32):
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return out


def same(a, b) -> bool:
    return gymnasium.utils.env_checker.data_equivalence(a, b, exact=True)


def test_same_seed_same_trajectory_and_seeds_differ():
    first = make(scenario="urban_night_car", include_image=True)
    second = make(scenario="urban_night_car", include_image=True)
    try:
        a = rollout(first, seed=5, steps=25)
        again = rollout(first, seed=5, steps=25)  # the same client after a reset
        fresh = rollout(second, seed=5, steps=25)  # another client
        other = rollout(second, seed=6, steps=25)
    finally:
        first.close()
        second.close()
    assert len(a) == 26
    assert same(a, again) and same(a, fresh)
    assert not np.array_equal(a[0][0]["image"], other[0][0]["image"])
    assert not same([s[2]["truth_box"] for s in a], [s[2]["truth_box"] for s in other])


def test_unseeded_reset_is_reproducible_from_the_scenario_seed():
    env = make(scenario=straight_car_config(), tracker=None)
    try:
        obs_a, _ = env.reset()
        obs_b, _ = env.reset()
        env.reset(seed=0)  # the scenario's seed: the first unseeded episode
        obs_c = env.unwrapped.last_step.image
    finally:
        env.close()
    assert np.array_equal(obs_a["image"], obs_c)
    assert not np.array_equal(obs_a["image"], obs_b["image"])  # next episode, new noise


def test_losing_the_target_terminates_after_the_timeout():
    env = make(scenario=straight_car_config(), lost_timeout_s=0.4)
    spin = np.array([0.0, 0.0, 0.0, 1.0], np.float32)  # yaw right at 1.5 rad/s
    try:
        env.reset(seed=0)
        rewards, lost = [], []
        for _ in range(100):
            _, reward, terminated, truncated, info = env.step(spin)
            rewards.append(reward)
            lost.append(info["lost_s"])
            if terminated or truncated:
                break
    finally:
        env.close()
    assert terminated and not truncated and not info["crashed"]
    assert info["lost_s"] == pytest.approx(0.44)  # 11 frames of 0.04 s: first beyond 0.4 s
    lost_rewards = [r for r, s in zip(rewards, lost, strict=True) if s > 0]
    assert len(lost_rewards) == 11
    assert lost_rewards[1:] == [-1.0] * 10  # -loss_penalty; constant action: no smoothing term
    assert 0.0 < rewards[0] <= 1.0


def test_truncated_at_the_scenario_duration():
    env = make(scenario=replace(straight_car_config(), duration_s=0.4), tracker=None)
    try:
        env.reset(seed=0)
        ends = [env.step(np.zeros(4, np.float32))[2:4] for _ in range(10)]
    finally:
        env.close()
    assert ends[:-1] == [(False, False)] * 9 and ends[-1] == (False, True)


def test_step_after_the_episode_ended_needs_a_reset():
    # Gymnasium's contract: after terminated or truncated, reset before stepping again.
    env = make(scenario=replace(straight_car_config(), duration_s=0.08), tracker=None,
               lost_timeout_s=0.0)
    still = np.zeros(4, np.float32)
    try:
        env.reset(seed=0)
        assert env.step(still)[2:4] == (False, False)
        assert env.step(still)[2:4] == (False, True)
        with pytest.raises(gymnasium.error.ResetNeeded, match=r"truncated=True at step 2.*"
                                                               r"call reset\(\) first"):
            env.step(still)
        env.reset(seed=0)
        env.step(still)  # a new episode steps again
    finally:
        env.close()
    # Terminated: yawing away loses the target (no tracker: lost = not visible).
    env = make(scenario=replace(straight_car_config(), duration_s=2.0), tracker=None,
               lost_timeout_s=0.0)
    spin = np.array([0.0, 0.0, 0.0, 1.0], np.float32)
    try:
        env.reset(seed=0)
        for _ in range(40):
            _, _, terminated, truncated, _ = env.step(spin)
            if terminated or truncated:
                break
        assert terminated and not truncated
        with pytest.raises(gymnasium.error.ResetNeeded, match="terminated=True"):
            env.step(spin)
    finally:
        env.close()


def test_step_and_reset_after_close_raise_clearly():
    env = make(scenario=straight_car_config(), tracker=None)
    env.reset(seed=0)
    env.close()
    env.close()  # idempotent
    with pytest.raises(gymnasium.error.ClosedEnvironmentError, match=r"step\(\) called after "
                                                                      r"close\(\)"):
        env.step(np.zeros(4, np.float32))
    with pytest.raises(gymnasium.error.ClosedEnvironmentError, match="after close"):
        env.reset(seed=0)


def test_crash_terminates_with_penalty():
    cfg = straight_car_config(pitch_rad=-math.atan2(1.5, 15.0))
    low = replace(cfg, world=replace(cfg.world, drone_start=replace(cfg.world.drone_start,
                                                                    height_m=1.5)))
    env = make(scenario=low, tracker=None)
    try:
        env.reset(seed=0)
        for _ in range(100):
            _, reward, terminated, _, info = env.step(np.array([0, 0, 1, 0], np.float32))
            if terminated:
                break
    finally:
        env.close()
    assert terminated and info["crashed"]
    assert reward < -9.0  # crash_penalty 10 on top of a step reward in [-1, 1]


def test_render_hud_frame():
    env = make(scenario=straight_car_config(), render_mode="rgb_array")
    try:
        env.reset(seed=0)
        env.step(env.action_space.sample())
        frame = env.render()
    finally:
        env.close()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] >= 640 and frame.shape[1] % SMALL[0] == 0


def test_async_vector_env():
    vec = gymnasium.make_vec(ID, num_envs=2, vectorization_mode="async",
                             scenario=straight_car_config(), resolution=SMALL)
    try:
        obs, info = vec.reset(seed=3)
        for _ in range(5):
            obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())
    finally:
        vec.close()
    assert obs["box"].shape == (2, 4) and obs["status"].shape == (2,)
    assert reward.shape == (2,) and np.all(np.isfinite(reward))
    assert not terminated.any() and not truncated.any()
    assert info["time_s"].tolist() == pytest.approx([0.2, 0.2])


def test_registration_entry_point_and_module_prefixed_id():
    (point,) = [e for e in entry_points(group="gymnasium.envs") if e.value.startswith("envs:")]
    assert (point.name, point.value) == ("adtrack", "envs:register_envs")
    script = textwrap.dedent(f"""
        import sys
        from importlib.metadata import entry_points
        import gymnasium
        from gymnasium.envs.registration import namespace
        ours = ("envs", "adtrack", "sim", "scenarios")
        assert not any(m in sys.modules for m in ours)
        # gymnasium 1.x: the module prefix imports the registering package
        env = gymnasium.make("envs:{ID}", scenario="urban_night_car", resolution=(64, 48))
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        # what gymnasium 0.26-0.29 did with the "gymnasium.envs" group at import
        del gymnasium.registry["{ID}"]
        for point in entry_points(group="gymnasium.envs"):
            with namespace(point.name):
                point.load()()
        assert gymnasium.spec("{ID}").entry_point == "envs.night_pursuit:NightPursuitEnv"
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("ok")


def test_servo_action_flies_what_the_loop_controller_flies():
    """Stepping with servo_action() reproduces PursuitLoop's own IBVS controller."""
    cfg = straight_car_config()
    with PursuitLoop(cfg, tracker="adtrack", controller="ibvs", resolution=SMALL) as loop:
        loop.reset(seed=4)
        expected = [loop.step() for _ in range(30)]
    env = make(scenario=cfg)
    try:
        env.reset(seed=4)
        got = []
        for _ in range(30):
            action = env.unwrapped.servo_action()
            assert action in env.action_space
            env.step(action)
            got.append(env.unwrapped.last_step)
    finally:
        env.close()
    # float32 actions: the setpoints agree to ~1e-7 relative (measured: positions to 4e-9 m)
    positions = np.array([s.drone.position for s in got])
    assert np.allclose(positions, [s.drone.position for s in expected], atol=1e-6)
    # the servo is chasing the car (measured 3.2 m/s with the calibrated dusk camera, 3.9
    # before; it speeds up as the car's box shrinks) and the drone follows it north (0.23 m)
    assert got[-1].setpoint.vx_forward > 2.0
    assert positions[-1, 1] - positions[0, 1] > 0.1
    assert [s.servo_mode for s in got] == [s.servo_mode for s in expected]
    assert np.allclose([s.track.box for s in got], [s.track.box for s in expected], atol=1e-3)
    with pytest.raises(RuntimeError, match="tracker=None"):
        NightPursuitEnv(cfg, tracker=None, resolution=SMALL).servo_action()


def test_argument_errors():
    cfg = straight_car_config()
    with pytest.raises(ValueError, match="render_mode"):
        NightPursuitEnv(cfg, render_mode="human")
    with pytest.raises(ValueError, match=r"unknown RewardConfig key\(s\) \['centre'\]"):
        NightPursuitEnv(cfg, reward={"centre": 1.0})
    with pytest.raises(ValueError, match=r"NightPursuitEnv\.lost_timeout_s"):
        NightPursuitEnv(cfg, lost_timeout_s=-1.0)
    with pytest.raises(TypeError, match="scenario must be"):
        NightPursuitEnv(42)
