"""Denoiser shapes and masks, condition handling, guidance wrapper and the sampling loop's hook."""

from __future__ import annotations

import pytest
import torch

from warp_physdiff.diffusion.denoiser import Condition, DenoiserConfig, MotionDenoiser, lengths_to_mask
from warp_physdiff.diffusion.guidance import ClassifierFreeGuidance
from warp_physdiff.diffusion.sampler import sample_loop
from warp_physdiff.diffusion.scheduler import DiffusionScheduler, SchedulerConfig

SMALL = DenoiserConfig(feature_dim=263, max_frames=32, width=32, layers=2, heads=2, ff_width=64, dropout=0.0,
                       text_dim=8, num_actions=3)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _model(seed=0, cfg=SMALL):
    torch.manual_seed(seed)
    m = MotionDenoiser(cfg).eval()
    with torch.no_grad():  # a non-zero null token, so conditional and unconditional differ in tests
        m.null_cond.normal_()
    return m


def _cond(B, g):
    return Condition(text_emb=torch.randn(B, 8, generator=g), action=torch.randint(0, 3, (B,), generator=g))


def test_default_size_and_shapes():
    cfg = DenoiserConfig(num_actions=30)
    m = MotionDenoiser(cfg)
    n = m.num_parameters()
    assert 5e6 < n < 7.5e6, n  # 8 layers, width 256: ~6.7 M parameters
    assert n * 4 < 30e6  # float32 weights under 30 MB
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 196, 263, generator=g)
    out = m(x, torch.tensor([3, 900]), Condition(action=torch.tensor([0, 29])))
    assert out.shape == (2, 196, 263)


def test_padding_mask_isolates_valid_frames():
    m = _model()
    g = torch.Generator().manual_seed(1)
    x = torch.randn(2, 20, 263, generator=g)
    mask = lengths_to_mask(torch.tensor([12, 20]), 20)
    cond = _cond(2, g)
    t = torch.tensor([5, 500])
    a = m(x, t, cond, mask)
    x2 = x.clone()
    x2[0, 12:] = 100.0 * torch.randn(8, 263, generator=g)  # change only the padded frames of sample 0
    b = m(x2, t, cond, mask)
    torch.testing.assert_close(a[0, :12], b[0, :12], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(a[1], b[1], rtol=1e-5, atol=1e-5)
    # A padded batch gives the same valid frames as the unpadded sample alone.
    c = m(x[:1, :12], t[:1], Condition(cond.text_emb[:1], None, cond.action[:1]), None)
    torch.testing.assert_close(a[0, :12], c[0], rtol=1e-4, atol=1e-5)


def test_conditions_change_the_output_and_masks_drop_them():
    m = _model()
    g = torch.Generator().manual_seed(2)
    x = torch.randn(2, 10, 263, generator=g)
    t = torch.tensor([100, 100])
    cond = _cond(2, g)
    full = m(x, t, cond)
    uncond = m(x, t, Condition())
    assert not torch.allclose(full, uncond)
    dropped = m(x, t, cond.dropped(torch.tensor([False, True])))
    torch.testing.assert_close(dropped[0], uncond[0])
    torch.testing.assert_close(dropped[1], full[1])
    text_only = m(x, t, Condition(text_emb=cond.text_emb))
    masked_action = m(x, t, Condition(cond.text_emb, None, cond.action, torch.tensor([False, False])))
    torch.testing.assert_close(text_only, masked_action)


def test_bad_inputs():
    m = _model()
    x = torch.randn(1, 10, 263)
    t = torch.tensor([1])
    with pytest.raises(ValueError, match="frames"):
        m(torch.randn(1, 33, 263), t, Condition())
    with pytest.raises(ValueError, match="x: expected shape"):
        m(torch.randn(1, 10, 262), t, Condition())
    with pytest.raises(ValueError, match="action"):
        m(x, t, Condition(action=torch.tensor([3])))
    with pytest.raises(ValueError, match="text_emb"):
        m(x, t, Condition(text_emb=torch.randn(1, 9)))
    with pytest.raises(ValueError, match="mask"):
        m(x, t, Condition(), torch.ones(1, 11, dtype=torch.bool))
    with pytest.raises(ValueError, match="heads"):
        DenoiserConfig(width=30, heads=4)
    with pytest.raises(ValueError, match="action"):
        MotionDenoiser(DenoiserConfig(width=32, layers=1, heads=2, ff_width=32, num_actions=0))(
            x, t, Condition(action=torch.tensor([0])))


def test_guidance_wrapper_formula():
    m = _model()
    g = torch.Generator().manual_seed(3)
    x = torch.randn(3, 9, 263, generator=g)
    t = torch.tensor([10, 400, 999])
    mask = lengths_to_mask(torch.tensor([9, 5, 7]), 9)
    cond = _cond(3, g)
    c, u = m(x, t, cond, mask), m(x, t, Condition(), mask)
    for s in (0.0, 1.0, 2.5):
        out = ClassifierFreeGuidance(m, s)(x, t, cond, mask)
        torch.testing.assert_close(out, u + s * (c - u), rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="scale"):
        ClassifierFreeGuidance(m, -1.0)


class _Oracle(torch.nn.Module):
    """Predicts the same x0 whatever the input."""

    def __init__(self, target):
        super().__init__()
        self.target = target
        self.config = DenoiserConfig(feature_dim=target.shape[-1], max_frames=target.shape[1], width=8, layers=1,
                                     heads=1, ff_width=8)

    def forward(self, x, t, cond, mask=None):
        return self.target.expand(x.shape[0], -1, -1)


def test_sampler_hook_steps_and_result():
    target = torch.randn(1, 12, 5, generator=torch.Generator().manual_seed(0))
    sch = DiffusionScheduler(SchedulerConfig(num_inference_steps=10))
    calls = []

    def hook(x0, i, t):
        calls.append((i, t))
        return x0 + 1.0

    out = sample_loop(_Oracle(target), sch, Condition(), torch.tensor([12, 8]), x0_hook=hook, hook_steps=[0, 8, 9],
                      generator=torch.Generator().manual_seed(0), progress=False)
    ts = sch.timesteps.tolist()
    assert calls == [(0, ts[0]), (8, ts[8]), (9, ts[9])] and ts[9] == 0
    assert out.shape == (2, 12, 5)
    # The last step returns the hooked x0: target + 1 on valid frames, zero on padding.
    torch.testing.assert_close(out[0], target[0] + 1.0)
    torch.testing.assert_close(out[1, :8], target[0, :8] + 1.0)
    assert torch.all(out[1, 8:] == 0)
    with pytest.raises(ValueError, match="lengths"):
        sample_loop(_Oracle(target), sch, Condition(), torch.tensor([0]), progress=False)
    with pytest.raises(ValueError, match="lengths"):
        sample_loop(_Oracle(target), sch, Condition(), torch.tensor([13]), progress=False)
    with pytest.raises(ValueError, match="hook_steps"):
        sample_loop(_Oracle(target), sch, Condition(), torch.tensor([5]), x0_hook=hook, hook_steps=[10],
                    progress=False)


def test_sampler_is_seeded():
    m = _model()
    sch = DiffusionScheduler(SchedulerConfig(num_inference_steps=5))
    cond = Condition(action=torch.tensor([1]))
    a = sample_loop(m, sch, cond, torch.tensor([6]), generator=torch.Generator().manual_seed(7), progress=False)
    b = sample_loop(m, sch, cond, torch.tensor([6]), generator=torch.Generator().manual_seed(7), progress=False)
    torch.testing.assert_close(a, b)
    assert torch.isfinite(a).all()
