"""PPO's pure functions against hand-computed numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from warp_physdiff.policy import ObsNormalizer, gae, gaussian_log_prob, policy_loss, value_loss


def test_gae_termination_and_truncation_hand_computed():
    # columns: env 0 runs on; env 1 terminates at t=0 and is truncated at t=1 (V(final obs) = 4);
    # env 2 both terminates and is truncated at t=2 (termination wins: no bootstrap from 10 or 7).
    rewards = torch.tensor([[1.0, 1.0, 0.0], [2.0, 1.0, 0.0], [3.0, 1.0, 1.0]])
    values = torch.tensor([[0.5, 1.0, 0.0], [1.0, 1.0, 0.0], [1.5, 1.0, 0.5]])
    next_value = torch.tensor([2.0, 1.0, 7.0])
    terminated = torch.tensor([[False, True, False], [False, False, False], [False, False, True]])
    truncated = torch.tensor([[False, False, False], [False, True, False], [False, False, True]])
    nan = float("nan")  # never read: where nothing is truncated, or where termination wins
    final_values = torch.tensor([[nan, nan, nan], [nan, 4.0, nan], [nan, nan, 10.0]])
    adv, ret = gae(rewards, values, next_value, terminated, truncated, final_values, gamma=0.9, lam=0.5)
    # env 0: deltas 1.4, 2.35, 3.3; A2 = 3.3, A1 = 2.35 + 0.45 * 3.3, A0 = 1.4 + 0.45 * A1
    # env 1: deltas 0, 1 + 0.9 * 4 - 1 = 3.6, 0.9; the recursion stops at both ends
    # env 2: deltas 0, 0.45, 0.5
    expected = torch.tensor([[3.12575, 0.0, 0.30375], [3.835, 3.6, 0.675], [3.3, 0.9, 0.5]])
    torch.testing.assert_close(adv, expected, rtol=0, atol=1e-6)
    torch.testing.assert_close(ret, expected + values, rtol=0, atol=1e-6)


def test_gae_matches_discounted_return_when_lambda_is_one_and_values_zero():
    g = torch.Generator().manual_seed(0)
    r = torch.rand(5, 3, generator=g)
    z = torch.zeros(5, 3)
    f = torch.zeros(5, 3, dtype=torch.bool)
    adv, _ = gae(r, z, torch.zeros(3), f, f, z, gamma=0.9, lam=1.0)
    disc = sum(0.9**k * r[k] for k in range(5))
    torch.testing.assert_close(adv[0], disc)


def test_gae_rejects_bad_shapes():
    z = torch.zeros(4, 2)
    f = torch.zeros(4, 2, dtype=torch.bool)
    with pytest.raises(ValueError, match="next_value"):
        gae(z, z, torch.zeros(3), f, f, z)
    with pytest.raises(ValueError, match="truncated"):
        gae(z, z, torch.zeros(2), f, f[:3], z)


def test_clipped_surrogate_hand_computed():
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.7], dtype=torch.float64)
    old = torch.tensor([0.1, -0.3, 0.2, -1.0], dtype=torch.float64)
    new = old + ratio.log()
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0], dtype=torch.float64)
    loss, info = policy_loss(new, old, adv, clip=0.2)
    # min(r A, clip(r) A): 1.2, 0.5, -1.1, -0.8 -> mean -0.05
    assert loss.item() == pytest.approx(0.05, abs=1e-12)
    assert info["clip_fraction"].item() == pytest.approx(0.75)
    kl = np.mean([(r - 1) - math.log(r) for r in (1.5, 0.5, 1.1, 0.7)])
    assert info["approx_kl"].item() == pytest.approx(kl, abs=1e-12)
    # the clipped side has no gradient
    new.requires_grad_(True)
    policy_loss(new, old, adv, 0.2)[0].backward()
    grad = new.grad.numpy()
    assert grad[0] == 0.0 and grad[3] == 0.0
    assert grad[1] == pytest.approx(-0.5 / 4) and grad[2] == pytest.approx(1.1 / 4)


def test_value_loss_hand_computed():
    assert value_loss(torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0])).item() == pytest.approx(0.5 * (1 + 4) / 2)


def test_gaussian_log_prob_matches_torch_distribution():
    g = torch.Generator().manual_seed(1)
    mean, a = torch.randn(7, 5, generator=g), torch.randn(7, 5, generator=g)
    std = torch.full((5,), 0.173)
    ref = torch.distributions.Normal(mean, std).log_prob(a).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(a, mean, std), ref)


def test_normalizer_running_stats_match_numpy_and_snapshot_is_applied_on_sync():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (5, 17, 1, 40)]
    norm = ObsNormalizer(4, clip=5.0)
    for b in batches:
        norm.observe(torch.as_tensor(b, dtype=torch.float32))
    allx = np.concatenate(batches).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(norm.mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), allx.var(0), rtol=1e-10)
    x = torch.tensor([[3.0, 3.0, 100.0, -100.0]])
    torch.testing.assert_close(norm(x), x.clamp(-5, 5))  # identity snapshot before sync
    norm.sync()
    y = norm(x)
    expect = np.clip((x.numpy() - allx.mean(0)) / np.sqrt(allx.var(0) + 1e-8), -5, 5)
    np.testing.assert_allclose(y.numpy(), expect, rtol=1e-5, atol=1e-6)
    assert y[0, 2].item() == 5.0 and y[0, 3].item() == -5.0
    with pytest.raises(ValueError, match="last axis 4"):
        norm.observe(torch.zeros(2, 3))
