"""The fast training path: SDPA attention equals nn.TransformerEncoder, the optimizer paths agree,
a training step reads nothing back to the host, and torch.compile captures the model whole."""

from __future__ import annotations

import copy
import shutil
import traceback

import pytest
import torch

from warp_physdiff.diffusion.data import WindowBatcher, synthetic_corpus
from warp_physdiff.diffusion.denoiser import Condition, DenoiserConfig, MotionDenoiser, _sinusoid, lengths_to_mask
from warp_physdiff.diffusion.scheduler import DiffusionScheduler
from warp_physdiff.diffusion.train import (TrainConfig, _param_groups, _set_optimizer_path, make_optimizer,
                                           make_train_step)

SMALL = DenoiserConfig(max_frames=24, width=32, layers=2, heads=4, ff_width=64, dropout=0.0, text_dim=16,
                       num_actions=3)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _reference_forward(m: MotionDenoiser, x, t, cond, mask):
    """The denoiser's forward as it was before the SDPA path: nn.TransformerEncoder with a key padding mask."""
    B, T, _ = x.shape
    emb = m.time_mlp(_sinusoid(t, m.config.width)) + m.condition_embedding(cond, B, x.device)
    tok = torch.cat([emb[:, None].to(x.dtype), m.input_proj(x)], 1)
    tok = m.input_dropout(tok + m.pos_enc[: T + 1][None].to(tok.dtype))
    pad = torch.cat([torch.zeros(B, 1, dtype=torch.bool), ~mask], 1)
    return m.output_proj(m.final_norm(m.encoder(tok, src_key_padding_mask=pad)[:, 1:]))


def _inputs(B=4, T=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, T, 263, generator=g)
    mask = lengths_to_mask(torch.tensor([T, 13, 5, 1][:B]), T)
    t = torch.randint(0, 1000, (B,), generator=g)
    cond = Condition(text_emb=torch.randn(B, 16, generator=g), action=torch.randint(0, 3, (B,), generator=g))
    return x, t, cond, mask


@pytest.mark.parametrize("train_mode", [False, True])
def test_sdpa_attention_equals_transformer_encoder(train_mode):
    torch.manual_seed(0)
    m = MotionDenoiser(SMALL).train(train_mode)
    x, t, cond, mask = _inputs()
    new = m(x, t, cond, mask)
    ref = _reference_forward(m, x, t, cond, mask)
    assert torch.allclose(new[mask], ref[mask], atol=1e-5, rtol=1e-5), (new - ref)[mask].abs().max()
    # Padded frames do not leak into valid ones.
    x2 = x.clone()
    x2[~mask] = 100.0
    assert torch.allclose(m(x2, t, cond, mask)[mask], new[mask], atol=1e-5)
    if train_mode:  # gradients too
        g_new = torch.autograd.grad(new[mask].square().sum(), list(m.parameters()))
        g_ref = torch.autograd.grad(ref[mask].square().sum(), list(m.parameters()))
        for a, b in zip(g_new, g_ref):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
    with torch.autocast("cpu", torch.bfloat16):  # the bf16 path keeps to bf16 rounding
        low = m(x, t, cond, mask).float()
    assert (low - ref)[mask].abs().max() < 0.05 * ref[mask].abs().max()


def test_attention_dropout_is_used_in_training():
    torch.manual_seed(0)
    m = MotionDenoiser(DenoiserConfig(max_frames=24, width=32, layers=1, heads=4, ff_width=64, dropout=0.5,
                                      text_dim=16, num_actions=3))
    x, t, cond, mask = _inputs()
    torch.manual_seed(1)
    a = m(x, t, cond, mask)
    torch.manual_seed(2)
    b = m(x, t, cond, mask)
    assert not torch.allclose(a, b)
    m.eval()
    assert torch.equal(m(x, t, cond, mask), m(x, t, cond, mask))


def _setup(batch=6, seed=0):
    corpus = synthetic_corpus(num_clips=8, frames=(10, 40), text_dim=16, num_actions=3, seed=seed)
    cfg = TrainConfig(corpus="synthetic", batch_size=batch, warmup_steps=2, steps=10, lr=1e-3, min_frames=8,
                      denoiser=SMALL)
    batcher = WindowBatcher(corpus, SMALL.max_frames, cfg.min_frames, "cpu")
    torch.manual_seed(seed)
    model = MotionDenoiser(SMALL).train()
    return cfg, batcher, model


def test_optimizer_paths_agree_and_survive_resume():
    cfg, batcher, model = _setup()
    opt = make_optimizer(model, cfg, "cpu")
    assert all(g["foreach"] is True for g in opt.param_groups)
    ref_model = copy.deepcopy(model)
    ref_opt = torch.optim.AdamW(_param_groups(ref_model, cfg.weight_decay), lr=cfg.lr, betas=(0.9, 0.999),
                                foreach=False)  # the per-parameter loop, PyTorch's CPU default before
    losses = []
    for m, o in ((model, opt), (ref_model, ref_opt)):
        step = make_train_step(m, o, batcher, DiffusionScheduler(), cfg, torch.Generator().manual_seed(3),
                               ema=copy.deepcopy(m).requires_grad_(False))
        losses.append(torch.stack([step(i) for i in range(4)]))
    assert torch.allclose(losses[0], losses[1], rtol=1e-5), losses
    for p, q in zip(model.parameters(), ref_model.parameters()):
        assert torch.allclose(p, q, atol=1e-6)
    # A checkpoint of the old (for-loop) optimizer loads into the new one and keeps the new path.
    opt2 = make_optimizer(MotionDenoiser(SMALL), cfg, "cpu")
    opt2.load_state_dict(ref_opt.state_dict())
    assert all(g["foreach"] is False for g in opt2.param_groups)  # load_state_dict restores saved flags ...
    _set_optimizer_path(opt2, fused=False)
    assert all(g["foreach"] is True and g["fused"] is None for g in opt2.param_groups)  # ... so we set them again
    # ... and into the fused one (the CUDA path), continuing the same trajectory as the old optimizer.
    fused_model = copy.deepcopy(ref_model)
    opt3 = torch.optim.AdamW(_param_groups(fused_model, cfg.weight_decay), lr=cfg.lr, fused=True)
    opt3.load_state_dict(copy.deepcopy(ref_opt.state_dict()))  # as read from a file: no shared tensors
    _set_optimizer_path(opt3, fused=True)
    assert all(g["fused"] is True and g["foreach"] is None for g in opt3.param_groups)
    assert all(s["step"].dtype == torch.float32 and int(s["step"]) == 4 for s in opt3.state.values())
    for m, o in ((ref_model, ref_opt), (fused_model, opt3)):
        step = make_train_step(m, o, batcher, DiffusionScheduler(), cfg, torch.Generator().manual_seed(9))
        step(4)
    for p, q in zip(ref_model.parameters(), fused_model.parameters()):
        assert torch.allclose(p, q, atol=1e-6)


_HOST_READS = ("item", "cpu", "numpy", "tolist", "__bool__", "__float__", "__int__", "__index__")


@pytest.mark.parametrize("pack_tokens", [0, 32])
def test_training_step_reads_nothing_back(monkeypatch, pack_tokens):
    """Every Tensor -> host read inside one step raises, except the range checks that run on CPU only.

    The optimizer is AdamW(fused=True), the CUDA path (its step counters live on the device). The
    packed batches are drawn on the host by design and sent to the device: no read back either.
    """
    cfg, batcher, model = _setup()
    cfg = TrainConfig(**{**cfg.__dict__, "pack_tokens": pack_tokens})
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, fused=True)
    step = make_train_step(model, opt, batcher, DiffusionScheduler(), cfg, torch.Generator().manual_seed(0),
                           ema=copy.deepcopy(model).requires_grad_(False))
    step(0)  # lazy state (optimizer moments) is made on the first step
    reads = []

    def guard(name, orig):
        def f(self, *a, **k):
            here = [fr for fr in traceback.extract_stack()[:-1] if "warp_physdiff" in fr.filename]
            if not (here and 'device.type == "cpu"' in (here[-1].line or "")):
                reads.append((name, here[-1] if here else None))
                raise AssertionError(f"host read Tensor.{name} in a training step")
            return orig(self, *a, **k)
        return f

    for name in _HOST_READS:
        monkeypatch.setattr(torch.Tensor, name, guard(name, getattr(torch.Tensor, name)))
    loss = step(1)
    monkeypatch.undo()
    assert not reads, reads
    assert loss.ndim == 0 and torch.isfinite(loss)


def test_compile_captures_the_whole_forward_and_backward():
    """torch.compile (aot_eager backend: the graph capture of --compile without a C++ build) takes the
    training forward as one graph, and its outputs and gradients equal eager mode."""
    torch._dynamo.reset()
    torch.manual_seed(0)
    m = MotionDenoiser(SMALL).train()
    x, t, cond, mask = _inputs()
    compiled = torch.compile(m, backend="aot_eager", fullgraph=True)
    out = compiled(x, t, cond, mask)
    ref = m(x, t, cond, mask)
    assert torch.allclose(out[mask], ref[mask], atol=1e-5)
    ga = torch.autograd.grad(out[mask].square().sum(), list(m.parameters()))
    gb = torch.autograd.grad(ref[mask].square().sum(), list(m.parameters()))
    assert all(torch.allclose(a, b, atol=1e-4, rtol=1e-4) for a, b in zip(ga, gb))


def test_shipped_weights_give_the_same_outputs():
    """The shipped denoiser loads unchanged (same state_dict keys) and the SDPA path reproduces the
    nn.TransformerEncoder outputs with its weights."""
    from warp_physdiff.diffusion.checkpoint import load_denoiser
    from warp_physdiff.diffusion.pipeline import shipped_weights

    try:
        path = shipped_weights()
    except FileNotFoundError:
        pytest.skip("no denoiser weights shipped in this checkout")
    m = load_denoiser(path, "cpu").model.eval()
    g = torch.Generator().manual_seed(0)
    B, T = 2, 60
    x = torch.randn(B, T, m.config.feature_dim, generator=g)
    mask = lengths_to_mask(torch.tensor([60, 33]), T)
    t = torch.tensor([10, 700])
    cond = Condition(text_emb=torch.nn.functional.normalize(torch.randn(B, m.config.text_dim, generator=g), dim=1),
                     action=torch.tensor([0, 5]), action_mask=torch.tensor([True, False]))
    with torch.no_grad():
        new, ref = m(x, t, cond, mask), _reference_forward(m, x, t, cond, mask)
    assert torch.allclose(new[mask], ref[mask], atol=1e-4, rtol=1e-4), (new - ref)[mask].abs().max()


def _unpack(packed, layout, B, T):
    """(R, L, D) frame slots -> (B, T, D) windows and their (B, T) mask."""
    seg, pos = layout.segment, layout.position
    out = torch.zeros(B, T, packed.shape[-1], dtype=packed.dtype)
    sel = layout.is_frame
    out[seg[sel], pos[sel] - 1] = packed[sel]
    mask = torch.zeros(B, T, dtype=torch.bool)
    mask[seg[sel], pos[sel] - 1] = True
    return out, mask


def test_packed_batches_and_forward_equal_the_padded_ones():
    import numpy as np

    corpus = synthetic_corpus(num_clips=8, frames=(3, 40), text_dim=16, num_actions=3, seed=1)
    batcher = WindowBatcher(corpus, SMALL.max_frames, 8, "cpu")
    B = 12
    x0, layout, cond = batcher.sample_packed(B, 32, np.random.default_rng(0), row_multiple=4)
    R, L, _ = x0.shape
    assert L == 32 and R % 4 == 0 and cond.action.shape == (B,) and cond.text_emb.shape == (B, 16)
    assert bool((layout.is_cond.sum(1) >= 2).any())  # rows shared by windows: attention must keep them apart
    # Every window is one condition token then its frames, contiguous in one row; windows do not overlap.
    win, mask = _unpack(x0, layout, B, SMALL.max_frames)
    lengths = mask.sum(1)
    assert bool(mask.any(1).all()) and int(lengths.max()) <= SMALL.max_frames
    assert int(layout.is_cond.sum()) == B and int(layout.is_frame.sum()) == int(lengths.sum())
    assert torch.equal(mask, lengths_to_mask(lengths, SMALL.max_frames))  # frames 1..n, none missing
    assert torch.all(x0[~layout.is_frame] == 0)
    for i in range(B):  # a contiguous normalised piece of a clip of its action
        n = int(lengths[i])
        clips = [c for c, a in zip(corpus.features, corpus.actions) if a == int(cond.action[i])]
        assert any(np.allclose(c[s:s + n], win[i, :n].numpy(), atol=1e-6) for c in clips for s in range(len(c) - n + 1))
    # The packed forward equals the padded forward on each window (eval and train mode without dropout).
    torch.manual_seed(0)
    m = MotionDenoiser(SMALL)
    t = torch.randint(0, 1000, (B,), generator=torch.Generator().manual_seed(1))
    for train_mode in (False, True):
        m.train(train_mode)
        got, _ = _unpack(m.forward_packed(x0, t, cond, layout), layout, B, SMALL.max_frames)
        want = m(win, t, cond, mask)
        assert torch.allclose(got[mask], want[mask], atol=1e-5), (got - want)[mask].abs().max()
    with pytest.raises(ValueError, match="row_tokens"):
        batcher.sample_packed(B, SMALL.max_frames, np.random.default_rng(0))


def test_packed_training_step_runs_and_learns():
    cfg, batcher, model = _setup(batch=8)
    cfg = TrainConfig(**{**cfg.__dict__, "pack_tokens": 32})
    opt = make_optimizer(model, cfg, "cpu")
    step = make_train_step(model, opt, batcher, DiffusionScheduler(), cfg, torch.Generator().manual_seed(0))
    losses = torch.stack([step(i) for i in range(10)])
    assert torch.isfinite(losses).all() and float(losses[-3:].mean()) < float(losses[:3].mean())
    with pytest.raises(ValueError, match="pack_tokens"):
        TrainConfig(pack_tokens=100)


def test_compile_captures_the_packed_forward():
    import numpy as np

    torch._dynamo.reset()
    torch.manual_seed(0)
    m = MotionDenoiser(SMALL).train()
    batcher = WindowBatcher(synthetic_corpus(num_clips=8, frames=(3, 40), text_dim=16, num_actions=3), 24, 8, "cpu")
    x0, layout, cond = batcher.sample_packed(6, 32, np.random.default_rng(0))
    t = torch.arange(6) * 100
    out = torch.compile(m.forward_packed, backend="aot_eager", fullgraph=True)(x0, t, cond, layout)
    assert torch.allclose(out[layout.is_frame], m.forward_packed(x0, t, cond, layout)[layout.is_frame], atol=1e-5)


def test_train_denoiser_packed_end_to_end(tmp_path):
    from diffusion_corpus import write_corpus

    from warp_physdiff.diffusion.checkpoint import read_checkpoint
    from warp_physdiff.diffusion.train import train_denoiser

    root = write_corpus(tmp_path / "c", frames=(20, 60))
    tiny = DenoiserConfig(max_frames=40, width=32, layers=1, heads=2, ff_width=64, dropout=0.0)
    kw = dict(corpus=str(root), out=str(tmp_path / "run"), batch_size=8, lr=2e-3, warmup_steps=5, min_frames=10,
              val_every=10, log_every=10, ckpt_every=10_000, progress=False, denoiser=tiny, pack_tokens=64)
    res = train_denoiser(TrainConfig(steps=20, **kw))
    assert res.step == 20 and res.loss == res.loss and res.val_loss == res.val_loss
    again = train_denoiser(TrainConfig(steps=25, **kw))  # resumes
    assert again.step == 25 and again.steps_this_run == 5
    data = read_checkpoint(again.checkpoint)
    assert data["step"] == 25 and data["train"]["pack_tokens"] == 64


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("c++") is None and shutil.which("g++") is None, reason="inductor needs a C++ compiler")
def test_inductor_compile_on_cpu():
    """--compile's real backend (inductor) on a tiny model: outputs and gradients equal eager mode
    (about 30 s of compilation on a shared core)."""
    torch._dynamo.reset()
    torch.manual_seed(0)
    m = MotionDenoiser(SMALL).train()
    x, t, cond, mask = _inputs()
    out = torch.compile(m, fullgraph=True)(x, t, cond, mask)
    ref = m(x, t, cond, mask)
    assert torch.allclose(out[mask], ref[mask], atol=1e-5)
    ga = torch.autograd.grad(out[mask].square().sum(), list(m.parameters()))
    gb = torch.autograd.grad(ref[mask].square().sum(), list(m.parameters()))
    assert all(torch.allclose(a, b, atol=1e-3, rtol=1e-3) for a, b in zip(ga, gb))
    torch._dynamo.reset()


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("pack_tokens", [0, 32])
def test_cuda_compiled_fused_step(pack_tokens):
    """On CUDA: the fused optimizer, bf16 autocast and the compiled forward train (padded and packed),
    and the compiled forward equals eager mode to bf16 rounding."""
    torch._dynamo.reset()
    corpus = synthetic_corpus(num_clips=8, frames=(10, 40), text_dim=16, num_actions=3)
    cfg = TrainConfig(corpus="synthetic", batch_size=16, warmup_steps=2, steps=20, lr=1e-3, min_frames=8,
                      denoiser=SMALL, pack_tokens=pack_tokens, compile=True)
    batcher = WindowBatcher(corpus, SMALL.max_frames, cfg.min_frames, "cuda")
    torch.manual_seed(0)
    model = MotionDenoiser(SMALL).cuda().train()
    opt = make_optimizer(model, cfg, "cuda")
    assert all(g["fused"] for g in opt.param_groups)
    fwd = torch.compile(model.forward_packed if pack_tokens else model)
    step = make_train_step(model, opt, batcher, DiffusionScheduler(), cfg, torch.Generator("cuda").manual_seed(0),
                           forward=fwd)
    losses = torch.stack([step(i) for i in range(20)]).cpu()
    assert torch.isfinite(losses).all() and float(losses[-5:].mean()) < float(losses[:5].mean())
    x, t, cond, mask = _inputs()
    x, t, mask = x.cuda(), t.cuda(), mask.cuda()
    cond = Condition(cond.text_emb.cuda(), None, cond.action.cuda(), None)
    model.eval()
    with torch.autocast("cuda", torch.bfloat16):
        a = torch.compile(model)(x, t, cond, mask).float()
        b = model(x, t, cond, mask).float()
    assert (a - b)[mask].abs().max() < 0.05 * b[mask].abs().max()
    torch._dynamo.reset()
