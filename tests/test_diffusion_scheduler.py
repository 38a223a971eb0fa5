"""Scheduler quantities against closed forms: cosine alpha-bar, add_noise, respacing, posterior, DDIM."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from warp_physdiff.diffusion.scheduler import DiffusionScheduler, SchedulerConfig, cosine_alpha_bar


def _f(t, T=1000, s=0.008):
    return math.cos((t / T + s) / (1 + s) * math.pi / 2) ** 2


def test_cosine_alpha_bar_closed_form():
    ab = cosine_alpha_bar(1000)
    assert ab.shape == (1000,)
    # Without the beta clip alpha_bar[t] = f(t + 1) / f(0); the 0.999 clip only bites at the very end.
    closed = np.array([_f(t + 1) / _f(0) for t in range(1000)])
    np.testing.assert_allclose(ab[:990], closed[:990], rtol=1e-10)
    assert np.all(np.diff(ab) < 0)
    assert ab[0] > 0.9999 and ab[-1] < 1e-6
    betas = 1 - ab / np.concatenate([[1.0], ab[:-1]])
    assert betas.max() <= 0.999 + 1e-12


def test_add_noise_matches_formula():
    sch = DiffusionScheduler()
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(4, 7, 5, generator=g, dtype=torch.float64)
    eps = torch.randn(4, 7, 5, generator=g, dtype=torch.float64)
    t = torch.tensor([0, 10, 500, 999])
    xt = sch.add_noise(x0, eps, t)
    for i, ti in enumerate(t.tolist()):
        a = sch.alphas_cumprod[ti]
        np.testing.assert_allclose(xt[i].numpy(), math.sqrt(a) * x0[i].numpy() + math.sqrt(1 - a) * eps[i].numpy(),
                                   rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="timesteps"):
        sch.add_noise(x0, eps, torch.tensor([0, 1, 2, 1000]))
    with pytest.raises(ValueError, match="noise"):
        sch.add_noise(x0, eps[:, :3], t)


def test_respacing_to_50():
    sch = DiffusionScheduler()
    sch.set_timesteps(50)
    ts = sch.timesteps.numpy()
    assert len(ts) == 50 and ts[0] == 999 and ts[-1] == 0
    assert np.all(np.diff(ts) < 0)
    np.testing.assert_array_equal(ts[::-1], np.round(np.linspace(0, 999, 50)).astype(int))
    tau = ts[::-1]
    np.testing.assert_allclose(sch.respaced_alphas_cumprod, sch.alphas_cumprod[tau], rtol=1e-14)
    # The respaced betas chain back to the same alpha-bar.
    np.testing.assert_allclose(np.cumprod(1 - sch.respaced_betas), sch.alphas_cumprod[tau], rtol=1e-10)
    # Without respacing the chain is the training chain.
    sch.set_timesteps(1000)
    np.testing.assert_allclose(sch.respaced_betas, sch.betas, rtol=1e-12)
    with pytest.raises(ValueError, match="num_inference_steps"):
        sch.set_timesteps(0)
    with pytest.raises(ValueError, match="num_inference_steps"):
        sch.set_timesteps(1001)


def test_posterior_against_gaussian_conditioning():
    """Mean and variance of q(x_{k-1} | x_k, x0) by conditioning the joint Gaussian directly."""
    sch = DiffusionScheduler()
    sch.set_timesteps(50)
    for k in (1, 7, 25, 49):
        ab, abp = sch.respaced_alphas_cumprod[k], sch.respaced_alphas_cumprod[k - 1]
        a_step = ab / abp
        # x_{k-1} = sqrt(abp) x0 + sqrt(1-abp) e1;  x_k = sqrt(a_step) x_{k-1} + sqrt(1-a_step) e2
        var_prev, cov, var_k = 1 - abp, math.sqrt(a_step) * (1 - abp), 1 - ab
        cond_var = var_prev - cov ** 2 / var_k
        # mean = sqrt(abp) x0 + cov/var_k (x_k - sqrt(ab) x0)
        coef_xt = cov / var_k
        coef_x0 = math.sqrt(abp) - coef_xt * math.sqrt(ab)
        np.testing.assert_allclose(sch.posterior_variance[k], cond_var, rtol=1e-9)
        np.testing.assert_allclose(sch.posterior_mean_coef_xt[k], coef_xt, rtol=1e-9)
        np.testing.assert_allclose(sch.posterior_mean_coef_x0[k], coef_x0, rtol=1e-9)


def test_ddpm_step_uses_posterior_and_noise():
    sch = DiffusionScheduler()
    sch.set_timesteps(50)
    x0 = torch.randn(2, 6, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    xt = torch.randn(2, 6, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    k, t = 30, int(sch.timesteps[50 - 1 - 30])
    out = sch.step(x0, t, xt, generator=torch.Generator().manual_seed(3)).prev_sample
    noise = torch.randn(xt.shape, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    expect = (sch.posterior_mean_coef_x0[k] * x0 + sch.posterior_mean_coef_xt[k] * xt
              + math.sqrt(sch.posterior_variance[k]) * noise)
    np.testing.assert_allclose(out.numpy(), expect.numpy(), rtol=1e-10, atol=1e-12)
    # The last step returns x0 itself.
    assert torch.equal(sch.step(x0, 0, xt).prev_sample, x0)
    with pytest.raises(ValueError, match="timestep"):
        sch.step(x0, 998, xt)


def test_ddim_deterministic_with_exact_x0():
    """With the true x0 and eta = 0, DDIM moves x_t = a x0 + b eps to x_prev = a' x0 + b' eps."""
    sch = DiffusionScheduler(SchedulerConfig(method="ddim"))
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(3, 5, 4, generator=g, dtype=torch.float64)
    eps = torch.randn(3, 5, 4, generator=g, dtype=torch.float64)
    ts = sch.timesteps.tolist()
    t, t_prev = ts[10], ts[11]
    xt = sch.add_noise(x0, eps, torch.full((3,), t))
    prev = sch.step(x0, t, xt).prev_sample
    expect = sch.add_noise(x0, eps, torch.full((3,), t_prev))
    np.testing.assert_allclose(prev.numpy(), expect.numpy(), rtol=1e-9, atol=1e-10)


def test_bad_config():
    with pytest.raises(ValueError, match="method"):
        DiffusionScheduler(SchedulerConfig(method="euler"))
    with pytest.raises(ValueError, match="ddim_eta"):
        DiffusionScheduler(SchedulerConfig(ddim_eta=2.0))
