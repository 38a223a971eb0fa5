"""Denoiser speed: training steps/s and windows/s, and sampling time (50 steps, guidance 2.5), on one device.

The training step is the one ``train-diffusion`` runs (:func:`warp_physdiff.diffusion.train.make_train_step`:
random windows from a :class:`WindowBatcher`, condition dropout, bf16 autocast on CUDA, AdamW (fused on
CUDA), gradient clipping, EMA), on a random corpus of the real shapes (1416 clips of 20-196 frames,
mean 108 as in the first corpus, 263 features, 384-d captions, 40 actions), so no corpus is needed;
the default architecture is randomly initialised unless ``--weights`` is given (speed does not
depend on the weights). ``--baseline`` also
times the step as it was before the speed work (``nn.TransformerEncoder`` attention, AdamW with
PyTorch's default path) on the same device, for a like-for-like speedup.

    python benchmarks/diffusion_speed.py --device cuda                 # batches 256, 512, 1024, eager and
                                                                       # compiled, padded and packed
    python benchmarks/diffusion_speed.py --device cuda --baseline      # ... and the old step
    python benchmarks/diffusion_speed.py --device cpu --quick          # a short CPU run

Needs torch, numpy and tqdm only (no Warp, MuJoCo, USD or trimesh); runs from the repository root
with or without the package installed.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # run as a script: import the checkout's package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from warp_physdiff.diffusion.data import WindowBatcher, synthetic_corpus  # noqa: E402
from warp_physdiff.diffusion.denoiser import (Condition, DenoiserConfig, MotionDenoiser,  # noqa: E402
                                              _sinusoid)
from warp_physdiff.diffusion.guidance import ClassifierFreeGuidance  # noqa: E402
from warp_physdiff.diffusion.sampler import sample_loop  # noqa: E402
from warp_physdiff.diffusion.scheduler import DiffusionScheduler  # noqa: E402
from warp_physdiff.diffusion.train import (TrainConfig, _param_groups, make_optimizer,  # noqa: E402
                                           make_train_step)


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class _BaselineDenoiser(MotionDenoiser):
    """The denoiser's forward before the speed work: ``nn.TransformerEncoder`` with a key padding mask."""

    def forward(self, x, timesteps, cond, mask=None):
        c = self.config
        B, T, _ = x.shape
        t = torch.as_tensor(timesteps, device=x.device).long()
        emb = self.time_mlp(_sinusoid(t, c.width)) + self.condition_embedding(cond, B, x.device)
        tokens = torch.cat([emb[:, None, :].to(x.dtype), self.input_proj(x)], 1)
        tokens = self.input_dropout(tokens + self.pos_enc[: T + 1][None].to(tokens.dtype))
        pad = torch.cat([torch.zeros(B, 1, dtype=torch.bool, device=x.device), ~mask.bool()], 1)
        return self.output_proj(self.final_norm(self.encoder(tokens, src_key_padding_mask=pad)[:, 1:]))


def build_step(arch: DenoiserConfig, state: dict | None, batcher: WindowBatcher, batch: int, steps: int,
               compile: bool, baseline: bool, compile_mode: str = "default", pack_tokens: int = 0):
    """The training step (``step_fn(step) -> loss``) of the current or the baseline path, and its model."""
    device = batcher.device
    torch.manual_seed(0)
    model = (_BaselineDenoiser if baseline else MotionDenoiser)(arch).to(device)
    if state is not None:
        model.load_state_dict(state)
    model.train()
    ema = copy.deepcopy(model).eval().requires_grad_(False)
    cfg = TrainConfig(corpus="synthetic", batch_size=batch, steps=steps, denoiser=arch, pack_tokens=pack_tokens)
    opt = (torch.optim.AdamW(_param_groups(model, cfg.weight_decay), lr=cfg.lr, betas=(0.9, 0.999)) if baseline
           else make_optimizer(model, cfg, device))
    own = model.forward_packed if pack_tokens else model
    fwd = torch.compile(own, mode=compile_mode) if compile else own
    return make_train_step(model, opt, batcher, DiffusionScheduler(), cfg,
                           torch.Generator(device=device).manual_seed(0), ema=ema, forward=fwd), model


def slots_per_step(batcher: WindowBatcher, batch: int, pack_tokens: int, draws: int = 20) -> float:
    """Mean token slots the model runs per step: B x (max_frames + 1) padded, R x L packed."""
    if not pack_tokens:
        return float(batch * (batcher.max_frames + 1))
    rng = np.random.default_rng(1)
    return float(np.mean([batcher.sample_packed(batch, pack_tokens, rng)[0].shape[0] * pack_tokens
                          for _ in range(draws)]))


def train_speed(arch: DenoiserConfig, state: dict | None, batcher: WindowBatcher, batch: int, steps: int,
                warmup: int, compile: bool, baseline: bool, compile_mode: str = "default",
                pack_tokens: int = 0) -> dict:
    """Steps/s of the training step at ``batch`` windows (``warmup`` untimed steps first)."""
    device = batcher.device
    step_fn, model = build_step(arch, state, batcher, batch, warmup + steps, compile, baseline, compile_mode,
                                pack_tokens)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    t0 = time.perf_counter()
    for i in range(warmup):
        step_fn(i)
    _sync(device)
    t1 = time.perf_counter()
    for i in range(warmup, warmup + steps):
        loss = step_fn(i)
    _sync(device)
    rate = steps / (time.perf_counter() - t1)
    res = {"path": "baseline" if baseline else ("packed" if pack_tokens else "current"),
           "compile": compile_mode if compile else False, "batch": batch,
           "steps_per_s": round(rate, 2), "windows_per_s": round(rate * batch, 1),
           "slots_per_step": round(slots_per_step(batcher, batch, pack_tokens)),
           "warmup_s": round(t1 - t0, 1), "final_loss": round(float(loss), 4)}
    if device.type == "cuda":
        res["peak_gib"] = round(torch.cuda.max_memory_allocated(device) / 2 ** 30, 2)
    del model, step_fn
    if compile:
        torch._dynamo.reset()
    if device.type == "cuda":
        torch.cuda.empty_cache()
    return res


_HOST_READS = ("item", "cpu", "numpy", "tolist", "__bool__", "__float__", "__int__", "__index__")
_PHASES = ("train.batch", "train.forward", "train.backward", "train.optimizer", "train.ema")


def profile_step(arch, state, batcher, batch: int, compile: bool, baseline: bool, steps: int = 3,
                 compile_mode: str = "default", pack_tokens: int = 0) -> dict:
    """Where one training step's time goes: torch.profiler over ``steps`` steps (after 2 warmup steps),
    host reads per step (Tensor.item/cpu/numpy/tolist/__bool__/__float__/__int__/__index__ calls, by
    caller), and on CUDA the synchronisations ``torch.cuda.set_sync_debug_mode`` reports."""
    import collections
    import traceback
    import warnings

    from torch.profiler import ProfilerActivity, profile

    device = batcher.device
    step_fn, model = build_step(arch, state, batcher, batch, 100, compile, baseline, compile_mode, pack_tokens)
    for i in range(2 if not compile else 4):
        step_fn(i)
    reads: collections.Counter = collections.Counter()
    originals = {n: getattr(torch.Tensor, n) for n in _HOST_READS}

    def counting(name, orig):
        def f(self, *a, **k):
            fr = traceback.extract_stack(limit=2)[0]
            reads[f"Tensor.{name} from {Path(fr.filename).name}:{fr.lineno} ({fr.name})"] += 1
            return orig(self, *a, **k)
        return f

    for n, f in originals.items():
        setattr(torch.Tensor, n, counting(n, f))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if device.type == "cuda":
                torch.cuda.set_sync_debug_mode("warn")
            step_fn(2)
            if device.type == "cuda":
                torch.cuda.set_sync_debug_mode("default")
    finally:
        for n, f in originals.items():
            setattr(torch.Tensor, n, f)
    _sync(device)
    syncs = [str(w.message).splitlines()[0] for w in caught if "synchroniz" in str(w.message)]
    acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if device.type == "cuda" else [])
    with profile(activities=acts) as prof:
        for i in range(3, 3 + steps):
            step_fn(i)
        _sync(device)
    ev = prof.key_averages()
    res = {"path": "baseline" if baseline else ("packed" if pack_tokens else "current"),
           "compile": compile_mode if compile else False, "batch": batch,
           "aten_calls_per_step": round(sum(e.count for e in ev if e.key.startswith("aten::")) / steps),
           "phase_cpu_ms_per_step": {e.key: round(e.cpu_time_total / 1e3 / steps, 2) for e in ev if e.key in _PHASES},
           "host_reads_per_step": dict(reads), "cuda_syncs_reported": syncs}
    if device.type == "cuda":
        kernels = [e for e in ev if e.device_type == torch.autograd.DeviceType.CUDA]
        res["cuda_kernels_per_step"] = round(sum(e.count for e in kernels) / steps)
        res["cuda_kernel_ms_per_step"] = round(sum(e.self_device_time_total for e in kernels) / 1e3 / steps, 2)
    sort = "self_cuda_time_total" if device.type == "cuda" else "self_cpu_time_total"
    res["table"] = ev.table(sort_by=sort, row_limit=15)
    del model, step_fn
    if compile:
        torch._dynamo.reset()
    return res


def sample_time(model, device, batch, frames, num_steps):
    model.eval()
    guided = ClassifierFreeGuidance(model, 2.5)
    cond = Condition(action=torch.zeros(batch, dtype=torch.long, device=device))
    lengths = torch.full((batch,), frames)
    sample_loop(guided, DiffusionScheduler(), cond, lengths, num_inference_steps=2, device=device, progress=False)
    _sync(device)
    t0 = time.perf_counter()
    sample_loop(guided, DiffusionScheduler(), cond, lengths, num_inference_steps=num_steps, device=device,
                progress=False)
    _sync(device)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--weights", default="", help="exported weights or checkpoint (default: random default architecture)")
    p.add_argument("--batch", type=int, nargs="+", default=[256, 512, 1024], help="training batches to time")
    p.add_argument("--compile", choices=["off", "on", "both"], default="both", help="torch.compile the forward")
    p.add_argument("--compile-mode", default="default",
                   choices=["default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs"],
                   help="torch.compile mode of the compiled runs")
    p.add_argument("--pack", choices=["off", "on", "both"], default="both",
                   help="pack the windows into rows (train-diffusion --pack-tokens) instead of padding")
    p.add_argument("--pack-tokens", type=int, default=256, help="tokens per packed row")
    p.add_argument("--baseline", action="store_true", help="also time the step before the speed work")
    p.add_argument("--steps", type=int, default=50, help="timed training steps per setting")
    p.add_argument("--warmup", type=int, default=10, help="untimed steps first (compilation happens here)")
    p.add_argument("--no-sample", action="store_true", help="skip the sampling times")
    p.add_argument("--quick", action="store_true", help="3 steps at batch 8, eager only, one sampling time (CPU)")
    p.add_argument("--threads", type=int, default=0, help="torch threads on CPU (0 = torch's default)")
    p.add_argument("--profile", action="store_true",
                   help="instead of timing: profile the baseline and the current step at the first --batch")
    p.add_argument("--json", default="", help="also write the results to this file")
    args = p.parse_args()
    device = torch.device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    if device.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    corpus = synthetic_corpus(num_clips=1416, frames=(20, 196), num_actions=40)  # the first corpus: 108 frames a clip
    if args.weights:
        from warp_physdiff.diffusion.checkpoint import load_denoiser

        loaded = load_denoiser(args.weights, device).model
        arch, state = loaded.config, loaded.state_dict()
    else:
        arch, state = DenoiserConfig(num_actions=40), None
    batcher = WindowBatcher(corpus, arch.max_frames, 40, device)
    batches, compiles = ([8], [False]) if args.quick else (args.batch, {"off": [False], "on": [True],
                                                                        "both": [False, True]}[args.compile])
    steps, warmup = (3, 1) if args.quick else (args.steps, args.warmup)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"cpu ({torch.get_num_threads()} threads)"
    res = {"device": name, "torch": torch.__version__, "parameters": sum(p.numel() for p in MotionDenoiser(arch).parameters()),
           "timed_steps": steps, "train": []}
    packs = {"off": [0], "on": [args.pack_tokens], "both": [0, args.pack_tokens]}[args.pack]
    if args.profile:
        for baseline, compile, pack in [(True, False, 0)] + [(False, c, k) for k in packs for c in compiles]:
            r = profile_step(arch, state, batcher, args.batch[0] if not args.quick else 8, compile, baseline,
                             compile_mode=args.compile_mode, pack_tokens=pack)
            table = r.pop("table")
            print(f"== {r['path']} step, compile={r['compile']}, batch {r['batch']}, {name}")
            print(json.dumps(r, indent=1))
            print(table)
        return
    print(f"{name}, torch {torch.__version__}; {steps} timed steps after {warmup} warmup steps")
    print(f"{'path':>8} {'compile':>15} {'batch':>5} {'steps/s':>8} {'windows/s':>10} {'slots/step':>10} "
          f"{'warmup s':>8} {'peak GiB':>8}")
    runs = ([(True, False, 0)] if args.baseline else []) + [(False, c, k) for k in packs for c in compiles]
    for baseline, compile, pack in runs:
        for b in batches:
            r = train_speed(arch, state, batcher, b, steps, warmup, compile, baseline, args.compile_mode, pack)
            res["train"].append(r)
            print(f"{r['path']:>8} {str(r['compile']):>15} {b:>5} {r['steps_per_s']:>8.2f} {r['windows_per_s']:>10.1f} "
                  f"{r['slots_per_step']:>10} {r['warmup_s']:>8.1f} {r.get('peak_gib', float('nan')):>8.2f}", flush=True)
    if not args.no_sample:
        model = MotionDenoiser(arch).to(device)
        if state is not None:
            model.load_state_dict(state)
        n = 5 if args.quick else 50
        for b in ((1,) if args.quick else (1, 64, 256)):
            res[f"sample_s_batch{b}_196frames_{n}steps"] = round(sample_time(model, device, b, 196, n), 3)
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
