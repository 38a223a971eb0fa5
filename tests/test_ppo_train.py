"""End-to-end PPO on a trivial env: the point mass learns to reach its target."""

from __future__ import annotations

import time

import pytest
import torch

from ppo_point_mass import PointMassEnv
from warp_physdiff.policy import Args, train


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _mean_reward(policy, env, steps=16):
    obs = env.reset()
    total = 0.0
    for _ in range(steps):
        obs, r, *_ = env.step(policy(obs))
        total += r.mean().item()
    return total / steps


def _greedy(obs):
    """Head straight for the target at full speed (per axis): near optimal."""
    return (obs[:, 2:] / 0.1).clamp(-1.0, 1.0)


def test_point_mass_learns_to_reach_target():
    args = Args(seed=0, epochs=60, num_steps=16, update_epochs=6, minibatch_size=256, hidden=(64, 64),
                policy_lr=3e-3, value_lr=3e-3, progress_bar=False)
    t0 = time.perf_counter()
    seen = []
    res = train(PointMassEnv(num_envs=64, horizon=16, seed=0), args, progress_fn=lambda e, m: seen.append(e))
    elapsed = time.perf_counter() - t0
    assert seen == list(range(1, 61))
    still = _mean_reward(lambda o: torch.zeros(o.shape[0], 2), PointMassEnv(num_envs=256, seed=7))
    greedy = _mean_reward(_greedy, PointMassEnv(num_envs=256, seed=7))
    learned = _mean_reward(res.model.act, PointMassEnv(num_envs=256, seed=7))
    print(f"standing still {still:.3f}, greedy {greedy:.3f}, trained {learned:.3f}, {elapsed:.1f} s")
    assert still < 0.2 and greedy > 0.65  # targets ~0.8 m away, reached in ~8 of 16 steps
    assert learned > 0.9 * greedy, (still, greedy, learned)
    assert res.metrics[-1]["charts/mean_reward"] > res.metrics[0]["charts/mean_reward"] + 0.2
