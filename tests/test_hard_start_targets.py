"""benchmarks/hard_start_targets.py on a library with one clip no body can follow."""

from __future__ import annotations

import sys

import torch
from conftest import REPO

from test_imitation_env import _still

sys.path.insert(0, str(REPO / "benchmarks"))


def test_the_clip_that_cannot_be_followed_is_the_one_named():
    from hard_start_targets import clip_failures

    from warp_physdiff.policy import ActorCritic

    torch.manual_seed(0)
    jump = _still(T=40)
    jump.root_pos[8:, 2] += 1.5  # a teleport 1.5 m up: every episode through it falls
    jump.name = "teleport"
    calm = _still(T=40)
    calm.name = "calm"
    policy = ActorCritic(790, 75, hidden=(16,)).eval()
    with torch.no_grad():
        policy.actor.mean_net[-1].weight.zero_()
        policy.actor.mean_net[-1].bias.zero_()
    rows = clip_failures([jump, calm], policy, num_envs=8, steps=60)
    assert [r["clip"] for r in rows] == ["teleport"]
    assert rows[0]["terminations"] > 0 and rows[0]["terminations"] == rows[0]["total_terminations"]
