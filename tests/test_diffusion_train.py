"""Training end to end on a synthetic corpus: overfitting one clip, checkpoints, resume, export, generation."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from diffusion_corpus import write_corpus
from warp_physdiff.diffusion.checkpoint import export_weights, load_denoiser, read_checkpoint, save_checkpoint
from warp_physdiff.diffusion.data import WindowBatcher, load_corpus
from warp_physdiff.diffusion.denoiser import DenoiserConfig
from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.diffusion.train import TrainConfig, train_denoiser

TINY = DenoiserConfig(max_frames=40, width=64, layers=2, heads=2, ff_width=128, dropout=0.0)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _cfg(corpus, out, **kw):
    base = dict(corpus=str(corpus), out=str(out), batch_size=16, lr=2e-3, warmup_steps=20, ema_decay=0.95,
                min_frames=40, val_every=0, log_every=50, ckpt_every=10_000, progress=False, denoiser=TINY)
    return TrainConfig(**(base | kw))


def test_window_batcher(tmp_path):
    root = write_corpus(tmp_path / "c", frames=(30, 120))
    corpus = load_corpus(root, "train")
    assert len(corpus.clip_ids) == 6 and corpus.action_names == ["walk", "jump", "dance"]
    b = WindowBatcher(corpus, max_frames=64, min_frames=40)
    x0, mask, cond = b.sample(64, torch.Generator().manual_seed(0))
    assert x0.shape == (64, 64, 263) and mask.shape == (64, 64)
    lengths = mask.sum(1)
    assert int(lengths.min()) >= min(30, min(len(f) for f in corpus.features)) and int(lengths.max()) <= 64
    assert torch.all(x0[~mask] == 0)
    assert cond.text_emb.shape == (64, 384) and cond.action.shape == (64,)
    # Every window is a contiguous, normalised piece of its clip.
    for i in range(8):
        L = int(lengths[i])
        w = x0[i, :L].numpy()
        clips = [(c - corpus.mean) / corpus.std for c, a in zip(corpus.features, corpus.actions) if a == int(cond.action[i])]
        assert any(np.allclose(c[s:s + L], w, atol=1e-5) for c in clips for s in range(len(c) - L + 1))
    with pytest.raises(ValueError, match="no test clip"):
        load_corpus(root, "test")
    with pytest.raises(ValueError, match="split"):
        load_corpus(root, "training")
    index = json.loads((root / "index.json").read_text())
    index["clips"][0]["captions"] = ["a caption written after the embeddings"]
    (root / "index.json").write_text(json.dumps(index))
    with pytest.raises(ValueError, match="stale embeddings"):
        load_corpus(root, "train")
    (root / "text_emb.npy").unlink()
    with pytest.raises(FileNotFoundError, match="embed-captions"):
        load_corpus(root, "train", require_text=True)


def test_overfits_one_clip_and_generates_it(tmp_path):
    root = write_corpus(tmp_path / "c", contents=("walk",), clips_per_content=1, frames=(40, 40))
    res = train_denoiser(_cfg(root, tmp_path / "run", steps=300))
    assert res.step == 300 and res.checkpoint.is_file()
    first = json.loads((tmp_path / "run" / "config.json").read_text())
    assert first["denoiser"]["num_actions"] == 1 and first["denoiser"]["text_dim"] == 384
    assert res.loss < 0.05, res.loss  # normalised features: the clip's variance is ~1
    gen = MotionGenerator.from_checkpoint(res.checkpoint)
    clip = np.load(root / "features" / "walk_00.npy")
    out = gen.generate([40], actions=["walk"], guidance_scale=1.0, num_inference_steps=20, method="ddim",
                       progress=False)[0]
    assert out.shape == (40, 263)
    rel = np.mean((out - clip) ** 2) / np.var(clip)
    assert rel < 0.1, rel
    # Hook plumbing: the hook sees raw features and its answer is used at the last step.
    seen = []

    def hook(x0, i, t):
        seen.append((i, t, float(x0[0, :40].mean())))
        return torch.zeros_like(x0) + 7.0

    out = gen.generate([40], actions=["walk"], num_inference_steps=5, x0_hook=hook, hook_steps=[4], progress=False)[0]
    assert [s[:2] for s in seen] == [(4, 0)] and abs(seen[0][2] - clip.mean()) < 0.3
    np.testing.assert_allclose(out, 7.0, rtol=1e-5)


def test_resume_export_and_bad_checkpoints(tmp_path):
    root = write_corpus(tmp_path / "c", frames=(40, 60))
    res = train_denoiser(_cfg(root, tmp_path / "run", steps=10, val_every=5, log_every=5))
    assert res.step == 10 and np.isfinite(res.val_loss)
    before = read_checkpoint(res.checkpoint)
    res2 = train_denoiser(_cfg(root, tmp_path / "run", steps=15))
    assert res2.step == 15 and res2.steps_this_run == 5
    after = read_checkpoint(res2.checkpoint)
    assert after["step"] == 15 and not torch.equal(before["model"]["output_proj.weight"], after["model"]["output_proj.weight"])
    # Resuming with another architecture is refused with the differing field named.
    with pytest.raises(ValueError, match="layers"):
        train_denoiser(_cfg(root, tmp_path / "run", steps=20, denoiser=DenoiserConfig(
            max_frames=40, width=64, layers=3, heads=2, ff_width=128)))
    # Exported weights: EMA only, loadable, and an expected architecture is checked.
    exported = export_weights(res2.checkpoint, tmp_path / "denoiser.pt")
    data = read_checkpoint(exported)
    assert "optimizer" not in data and "ema" not in data and data["trained_steps"] == 15
    assert data["model"]["output_proj.weight"].dtype == torch.float16
    torch.testing.assert_close(data["model"]["output_proj.weight"], after["ema"]["output_proj.weight"].half())
    full = read_checkpoint(export_weights(res2.checkpoint, tmp_path / "denoiser32.pt", dtype="float32"))
    torch.testing.assert_close(full["model"]["output_proj.weight"], after["ema"]["output_proj.weight"])
    logged = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert {"losses/val_mse_ema", "losses/train_mse"} <= {r["tag"] for r in logged}
    bundle = load_denoiser(exported)
    assert bundle.actions == ["walk", "jump", "dance"] and bundle.model.config.layers == 2
    with pytest.raises(ValueError, match="width"):
        load_denoiser(exported, expected=DenoiserConfig(max_frames=40, width=128, layers=2, heads=2, ff_width=128,
                                                        text_dim=384, num_actions=3))
    # Files that are not denoiser checkpoints.
    torch.save({"policy": {}}, tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="not a diffusion denoiser checkpoint"):
        load_denoiser(tmp_path / "policy.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        load_denoiser(tmp_path / "junk.pt")
    bad = dict(data)
    bad["model"] = {k: v for k, v in data["model"].items() if k != "output_proj.bias"}
    save_checkpoint(tmp_path / "bad.pt", {k: v for k, v in bad.items() if k not in ("format", "version")})
    with pytest.raises(ValueError, match="do not fit"):
        load_denoiser(tmp_path / "bad.pt")


def test_generation_input_errors(tmp_path):
    root = write_corpus(tmp_path / "c", frames=(40, 50))
    res = train_denoiser(_cfg(root, tmp_path / "run", steps=1))
    gen = MotionGenerator.from_checkpoint(res.checkpoint)
    with pytest.raises(ValueError, match="unknown action"):
        gen.generate([20], actions=["swim"], progress=False)
    with pytest.raises(ValueError, match=r"lengths\[0\]"):
        gen.generate([0], actions=["walk"], progress=False)
    with pytest.raises(ValueError, match=r"lengths\[1\]"):
        gen.generate([20, 41], actions=["walk", "jump"], progress=False)
    with pytest.raises(ValueError, match="empty or whitespace"):
        gen.generate([20], texts=["   "], progress=False)
    with pytest.raises(ValueError, match="expected 1 names"):
        gen.generate([20], actions=["walk", "jump"], progress=False)
    out = gen.generate([12, 20], actions=["walk", "dance"], num_inference_steps=3, progress=False)
    assert [o.shape for o in out] == [(12, 263), (20, 263)]
    # Two prompts of different classes are generated in one batch from one seed, reproducibly.
    again = gen.generate([12, 20], actions=["walk", "dance"], num_inference_steps=3, progress=False)
    np.testing.assert_array_equal(out[1], again[1])


def test_train_command(tmp_path, capsys):
    from warp_physdiff.cli import main

    root = write_corpus(tmp_path / "c", frames=(40, 50))
    args = ["train-diffusion", "--corpus", str(root), "--out", str(tmp_path / "run"), "--steps", "3",
            "--batch-size", "4", "--layers", "1", "--width", "32", "--heads", "2", "--ff-width", "64",
            "--val-every", "0", "--no-progress", "--export", str(tmp_path / "w.pt")]
    assert main(args) == 0
    assert "step 3 (3 this run" in capsys.readouterr().out
    assert load_denoiser(tmp_path / "w.pt").model.config.width == 32
    # canonical windows, padded and packed, with validation on the val split's canonical windows
    for name, extra in (("padded", []), ("packed", ["--pack-tokens", "256"])):
        out = tmp_path / name
        assert main(["train-diffusion", "--corpus", str(root), "--out", str(out), "--steps", "3", "--batch-size", "4",
                     "--layers", "1", "--width", "32", "--heads", "2", "--ff-width", "64", "--val-every", "3",
                     "--no-progress", "--canonical-windows", *extra]) == 0
        assert json.loads((out / "config.json").read_text())["canonical_windows"] is True
        vals = [r["value"] for r in map(json.loads, (out / "log.jsonl").read_text().splitlines())
                if r["tag"] == "losses/val_mse_ema"]
        assert vals and all(np.isfinite(vals))
    assert main(["train-diffusion", "--corpus", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r2")]) == 2
    assert "index.json" in capsys.readouterr().err


def test_sigterm_stops_checkpoints_and_exports(tmp_path, capsys, monkeypatch):
    """A SIGTERM mid-run (a scheduler's preemption) ends training after the current step; the
    checkpoint holds that step, the weights are exported and the handlers are put back."""
    import os
    import signal

    import warp_physdiff.diffusion.train as train_mod
    from warp_physdiff.cli import main

    real = train_mod.make_train_step

    def make_step(*a, **kw):
        inner = real(*a, **kw)

        def step_fn(step):
            loss = inner(step)
            if step == 4:  # the fifth step: the signal arrives while it runs
                os.kill(os.getpid(), signal.SIGTERM)
            return loss
        return step_fn

    monkeypatch.setattr(train_mod, "make_train_step", make_step)
    before = signal.getsignal(signal.SIGTERM)
    root = write_corpus(tmp_path / "c", frames=(40, 50))
    args = ["train-diffusion", "--corpus", str(root), "--out", str(tmp_path / "run"), "--steps", "1000",
            "--batch-size", "4", "--layers", "1", "--width", "32", "--heads", "2", "--ff-width", "64",
            "--val-every", "0", "--no-progress", "--export", str(tmp_path / "w.pt")]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "SIGTERM received: stopping at step 5" in out and "step 5 (5 this run" in out
    assert read_checkpoint(tmp_path / "run" / "ckpt.pt")["step"] == 5
    assert load_denoiser(tmp_path / "w.pt").model.config.width == 32
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("quantize", ["uint8", "float16"])
def test_pack_round_trip(tmp_path, quantize, capsys):
    from warp_physdiff.cli import main

    root = write_corpus(tmp_path / "c", frames=(40, 60))
    out = tmp_path / "pack.npz"
    assert main(["pack-diffusion-data", "--corpus", str(root), "--out", str(out), "--quantize", quantize]) == 0
    assert "packing error" in capsys.readouterr().out
    for split in ("train", "val"):
        a, b = load_corpus(root, split), load_corpus(out, split)
        assert a.clip_ids == b.clip_ids and a.action_names == b.action_names
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.caption_rows == b.caption_rows and b.text_model == "synthetic"
        np.testing.assert_array_equal(a.text_emb, b.text_emb)
        np.testing.assert_array_equal(a.std, b.std)
        for x, y in zip(a.features, b.features):
            assert x.shape == y.shape
            tol = (x.max(0) - x.min(0)) / 255 * 0.5 + 1e-6 if quantize == "uint8" else np.abs(x) * 1e-3 + 1e-4
            assert np.all(np.abs(x - y) <= tol)
            if quantize == "uint8":  # per clip, each dimension's min and max come back exactly
                np.testing.assert_allclose(y.min(0), x.min(0), rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(y.max(0), x.max(0), rtol=1e-6, atol=1e-5)
    with pytest.raises(ValueError, match="no test clip"):
        load_corpus(out, "test")
    # Training reads a pack like a corpus folder.
    res = train_denoiser(_cfg(out, tmp_path / "run", steps=2))
    assert res.step == 2


def test_sample_command(tmp_path, capsys):
    from warp_physdiff.cli import main

    root = write_corpus(tmp_path / "c", frames=(40, 50))
    res = train_denoiser(_cfg(root, tmp_path / "run", steps=1))
    out = tmp_path / "samples"
    assert main(["sample-diffusion", "--weights", str(res.checkpoint), "--action", "walk", "--action", "jump",
                 "--seconds", "1.5", "--steps", "3", "--out", str(out)]) == 0
    prompts = json.loads((out / "prompts.json").read_text())
    assert [p["action"] for p in prompts] == ["walk", "jump"] and prompts[0]["frames"] == 30
    assert np.load(out / "sample_01.npy").shape == (30, 263)
    assert main(["sample-diffusion", "--weights", str(res.checkpoint), "--action", "fly", "--seconds", "1", "--out", str(out)]) == 2
    assert "unknown action" in capsys.readouterr().err
    assert main(["sample-diffusion", "--weights", str(res.checkpoint), "--action", "walk", "--seconds", "3",
                 "--out", str(out)]) == 2  # 60 frames > this model's 40
    assert "lengths[0]" in capsys.readouterr().err


def test_shipped_weights():
    from warp_physdiff.diffusion.pipeline import shipped_weights

    try:
        path = shipped_weights()
    except FileNotFoundError:
        pytest.skip("no denoiser weights shipped in this checkout")
    assert path.stat().st_size < 30e6
    gen = MotionGenerator.from_checkpoint()
    assert len(gen.bundle.actions) == gen.model.config.num_actions > 0 and gen.max_frames == 196
    assert gen.bundle.text_model == "sentence-transformers/all-MiniLM-L6-v2"
    out = gen.generate([20], actions=[gen.bundle.actions[0]], num_inference_steps=3, progress=False)[0]
    assert out.shape == (20, 263) and np.isfinite(out).all()
    # the denoiser and the evaluator were trained on features of one build: their normalisations
    # agree (a denoiser of an older feature build would make every FID against a corpus built now
    # meaningless)
    from warp_physdiff.metrics.evaluator import Evaluator

    try:
        ev = Evaluator.load()
    except FileNotFoundError:
        return
    ev.check_normalization(gen.bundle.mean, gen.bundle.std)


def test_init_from_starts_a_new_run_from_other_weights(tmp_path):
    root = write_corpus(tmp_path / "c", frames=(40, 60))
    first = train_denoiser(_cfg(root, tmp_path / "a", steps=10))
    exported = export_weights(first.checkpoint, tmp_path / "a.pt", dtype="float32")
    ema = read_checkpoint(first.checkpoint)["ema"]
    # one step at learning rate 0: the new run's weights are the given checkpoint's EMA, from the
    # exported file or ckpt.pt
    for src in (exported, first.checkpoint):
        out = tmp_path / f"b_{src.stem}"
        res = train_denoiser(_cfg(root, out, steps=1, lr=0.0, init_from=str(src)))
        data = read_checkpoint(res.checkpoint)
        assert data["step"] == 1
        for k, v in ema.items():
            torch.testing.assert_close(data["model"][k], v)
    res = train_denoiser(_cfg(root, tmp_path / "c_run", steps=5, init_from=str(exported)))
    assert res.step == 5 and res.steps_this_run == 5
    # a resumed run ignores init_from; another architecture is refused with the field named
    assert train_denoiser(_cfg(root, tmp_path / "c_run", steps=7, init_from=str(exported))).steps_this_run == 2
    with pytest.raises(ValueError, match="layers"):
        train_denoiser(_cfg(root, tmp_path / "d", steps=1, init_from=str(exported), denoiser=DenoiserConfig(
            max_frames=40, width=64, layers=3, heads=2, ff_width=128)))
    torch.save({"policy": {}}, tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="not a diffusion denoiser checkpoint"):
        train_denoiser(_cfg(root, tmp_path / "e", steps=1, init_from=str(tmp_path / "policy.pt")))


def test_validation_batch_and_the_val_benchmark(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        import diffusion_val
    finally:
        sys.path.pop(0)

    from warp_physdiff.diffusion.scheduler import DiffusionScheduler
    from warp_physdiff.diffusion.train import validation_batch

    root = write_corpus(tmp_path / "c", frames=(40, 60))
    res = train_denoiser(_cfg(root, tmp_path / "run", steps=10, val_every=10))
    logged = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    val_logged = [r["value"] for r in logged if r["tag"] == "losses/val_mse_ema"][-1]
    exported = export_weights(res.checkpoint, tmp_path / "w.pt", dtype="float32")
    # the benchmark's fixed batch is the training run's (16 windows, seed 12345, CPU): the same number
    row = diffusion_val.score(str(exported), str(root), windows=16, seeds=[12345])
    assert row["own"] == pytest.approx(val_logged, rel=1e-5)
    # the model's statistics are this corpus's: its own units are the corpus's, and so is the
    # corpus-statistics score; the parts' errors average to the whole by their widths
    assert row["corpus"] == pytest.approx(row["own"], rel=1e-5)
    assert diffusion_val.score(str(exported), str(root), 16, [12345], stats="corpus")["own"] == pytest.approx(row["own"], rel=1e-5)
    from warp_physdiff.motion.humanml3d import FEATURE_SLICES

    widths = {k: sl.stop - sl.start for k, sl in FEATURE_SLICES.items()}
    assert sum(row[f"corpus_{k}"] * w for k, w in widths.items()) / sum(widths.values()) == pytest.approx(row["corpus"], rel=1e-5)
    # the same seed draws the same windows and noise whatever the normalisation
    val = load_corpus(root, "val")
    a = validation_batch(WindowBatcher(val, 40), 8, 1000, seed=3)
    val.mean, val.std = val.mean + 1.0, val.std * 2.0
    b = validation_batch(WindowBatcher(val, 40), 8, 1000, seed=3)
    torch.testing.assert_close(a[1], b[1])
    torch.testing.assert_close(a[4], b[4])
    torch.testing.assert_close(a[3], b[3])
    m = a[1][..., None]
    ref_mean, ref_std = val.mean - 1.0, val.std / 2.0
    feat_a = a[0] * torch.from_numpy(ref_std) + torch.from_numpy(ref_mean)
    feat_b = b[0] * torch.from_numpy(val.std) + torch.from_numpy(val.mean)
    torch.testing.assert_close(feat_a * m, feat_b * m, atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError, match="stats"):
        diffusion_val.score(str(exported), str(root), 16, [12345], stats="pack")


def test_val_lines_before_the_first_log_step_show_a_train_mse(tmp_path, capsys):
    root = write_corpus(tmp_path / "c", frames=(40, 60))
    train_denoiser(_cfg(root, tmp_path / "run", steps=4, val_every=2, log_every=50))
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("step 2:")]
    assert len(lines) == 1 and "train mse nan" not in lines[0]
    assert float(lines[0].split("train mse ")[1].split(",")[0]) > 0


def _motion_corpus():
    """A FeatureCorpus of three real feature clips (a gait and two smooth random motions)."""
    from _features_synth import gait, random_smooth

    from warp_physdiff.diffusion.data import FeatureCorpus
    from warp_physdiff.motion import humanml3d as h
    from warp_physdiff.motion.ops import resample

    feats = []
    for m in (gait(T=180), random_smooth(T=150, seed=1), random_smooth(T=120, seed=2)):
        m20 = resample(m, 20.0)
        feats.append(h.joints_to_features(m20.joints, m20.joint_quat)[0].astype(np.float32))
    allf = np.concatenate(feats)
    std = np.maximum(allf.std(0), 1e-2).astype(np.float32)
    emb = np.eye(3, 8, dtype=np.float32)
    return FeatureCorpus(["a", "b", "c"], feats, ["walk", "wander"], np.array([0, 1, 1]), [[0], [1], [2]], emb,
                         "random", allf.mean(0).astype(np.float32), std, 20.0)


def test_canonical_windows_batcher_padded_and_packed():
    """canonical=True gives each drawn window the features of its own joints: the plain batcher's
    window (same draw) through canonical_windows, padded and packed alike."""
    from warp_physdiff.motion.humanml3d import canonical_windows

    corpus = _motion_corpus()
    mean, std = torch.from_numpy(corpus.mean), torch.from_numpy(corpus.std)
    plain = WindowBatcher(corpus, max_frames=64, min_frames=20)
    canon = WindowBatcher(corpus, max_frames=64, min_frames=20, canonical=True)
    a, mask, cond_a = plain.sample(32, torch.Generator().manual_seed(4))
    b, mask_b, cond_b = canon.sample(32, torch.Generator().manual_seed(4))
    assert torch.equal(mask, mask_b) and torch.equal(cond_a.action, cond_b.action)
    lengths = mask.sum(1)
    ref = canonical_windows((a * std + mean).double(), lengths)
    ref = ((ref - mean.double()) / std.double()) * mask[..., None]
    torch.testing.assert_close(b.double(), ref, atol=2e-4, rtol=0)
    assert torch.all(b[~mask] == 0)
    assert (a - b).abs().amax() > 1e-2  # the windows not starting a clip change

    pa, layout, _ = plain.sample_packed(24, 96, np.random.default_rng(7))
    pb, layout_b, _ = canon.sample_packed(24, 96, np.random.default_rng(7))
    assert torch.equal(layout.segment, layout_b.segment)
    for w in range(24):
        slots = (layout.segment == w) & layout.is_frame
        order = torch.argsort(layout.position[slots])
        rows_a, rows_b = pa[slots][order], pb[slots][order]
        n = rows_a.shape[0]
        want = canonical_windows((rows_a * std + mean).double()[None], torch.tensor([n]))[0]
        torch.testing.assert_close(rows_b.double(), (want - mean.double()) / std.double(), atol=2e-4, rtol=0)
    assert torch.all(pb[~layout.is_frame] == 0)
    with pytest.raises(ValueError, match="facing_sigma"):
        WindowBatcher(corpus, max_frames=64, canonical=True, facing_sigma=-1.0)


def test_clip_start_fraction(tmp_path):
    """clip_start_fraction=1 starts every window at its clip's first frame, padded and packed; 0.5
    about half of them; out of [0, 1] is refused."""
    corpus = load_corpus(write_corpus(tmp_path / "c", frames=(60, 120)), "train")
    clips = [torch.from_numpy((c - corpus.mean) / corpus.std) for c in corpus.features]

    def starts_at_zero(rows):
        return any(len(c) >= len(rows) and torch.allclose(c[:len(rows)], rows, atol=1e-5) for c in clips)

    b = WindowBatcher(corpus, max_frames=40, min_frames=10, clip_start_fraction=1.0)
    x0, mask, _ = b.sample(32, torch.Generator().manual_seed(1))
    assert all(starts_at_zero(x0[i, :int(mask[i].sum())]) for i in range(32))
    px, layout, _ = b.sample_packed(16, 64, np.random.default_rng(2))
    for w in range(16):
        slots = (layout.segment == w) & layout.is_frame
        assert starts_at_zero(px[slots][torch.argsort(layout.position[slots])])
    half = WindowBatcher(corpus, max_frames=40, min_frames=10, clip_start_fraction=0.5)
    x0, mask, _ = half.sample(200, torch.Generator().manual_seed(3))
    share = np.mean([starts_at_zero(x0[i, :int(mask[i].sum())]) for i in range(200)])
    assert 0.35 < share < 0.7
    with pytest.raises(ValueError, match="clip_start_fraction"):
        WindowBatcher(corpus, max_frames=40, clip_start_fraction=1.5)
    with pytest.raises(ValueError, match="clip_start_fraction"):
        TrainConfig(corpus="x", clip_start_fraction=-0.1)
