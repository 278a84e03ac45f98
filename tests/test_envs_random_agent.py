"""A random agent drives NightPursuit-v0 (tracker in the loop, gimbal under agent control) for
1,000 steps: every observation stays in its space, rewards stay in their range, episodes end
and restart cleanly.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np

import envs

STEPS = 1000


def test_random_agent_runs_1000_steps():
    env = gymnasium.make(envs.NIGHT_PURSUIT_ID, scenario="urban_night_car", resolution=(96, 72),
                         agent_gimbal=True)
    env.action_space.seed(0)
    space = env.observation_space
    cfg = env.unwrapped.reward_config
    low = -cfg.loss_penalty - cfg.smooth_weight * 4.0 - cfg.crash_penalty
    high = cfg.centre_weight + cfg.range_weight
    episodes, ends, rewards = 1, [], []
    try:
        obs, _ = env.reset(seed=0)
        assert space.contains(obs)
        for _ in range(STEPS):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert space.contains(obs)
            rewards.append(reward)
            if terminated or truncated:
                ends.append((terminated, truncated, info["crashed"], info["lost_s"]))
                obs, _ = env.reset()
                assert space.contains(obs)
                episodes += 1
    finally:
        env.close()
    assert len(rewards) == STEPS
    assert all(math.isfinite(r) and low <= r <= high for r in rewards)
    # a random agent loses the car: episodes end by termination (lost for > 2 s, or a crash)
    assert episodes > 1
    for terminated, truncated, crashed, lost_s in ends:
        assert terminated and not truncated
        assert crashed or lost_s > 2.0
    assert np.mean(rewards) < 0.5
