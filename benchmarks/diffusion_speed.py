"""Denoiser speed: training steps/s and sampling time (50 steps, guidance 2.5) on one device.

Uses a randomly initialised model of the default architecture unless --weights is given (the
speed does not depend on the weights) and random normalised windows, so it needs no corpus.

    python benchmarks/diffusion_speed.py --device cuda            # on a GPU machine
    python benchmarks/diffusion_speed.py --device cpu --quick      # a short CPU run
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from warp_physdiff.diffusion import (ClassifierFreeGuidance, Condition, DenoiserConfig, DiffusionScheduler,
                                     MotionDenoiser, lengths_to_mask, load_denoiser, sample_loop)
from warp_physdiff.diffusion.train import masked_mse


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def train_speed(model, device, batch, steps, amp):
    sch = DiffusionScheduler()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    T, D = model.config.max_frames, model.config.feature_dim
    x0 = torch.randn(batch, T, D, device=device)
    mask = lengths_to_mask(torch.randint(40, T + 1, (batch,), device=device), T)
    cond = Condition(action=torch.randint(0, max(1, model.config.num_actions), (batch,), device=device))
    model.train()

    def step():
        t = sch.sample_timesteps(batch, device)
        with torch.autocast(device.type, torch.bfloat16, enabled=amp):
            loss = masked_mse(model(sch.add_noise(x0, torch.randn_like(x0), t), t, cond, mask), x0, mask)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(3):
        step()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    return steps / (time.perf_counter() - t0)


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
    p.add_argument("--weights", default="", help="exported weights (default: random default architecture)")
    p.add_argument("--batch", type=int, default=256, help="training batch")
    p.add_argument("--quick", action="store_true", help="few steps, small batches (CPU)")
    args = p.parse_args()
    device = torch.device(args.device)
    if device.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = True
    model = (load_denoiser(args.weights, device).model if args.weights
             else MotionDenoiser(DenoiserConfig(num_actions=40)).to(device))
    train_steps, batch = (3, 8) if args.quick else (50, args.batch)
    res = {"device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
           "parameters": model.num_parameters(), "train_batch": batch,
           "train_steps_per_s": train_speed(model, device, batch, train_steps, amp=device.type == "cuda")}
    n = 5 if args.quick else 50
    for b in ((1,) if args.quick else (1, 64, 256)):
        res[f"sample_s_batch{b}_196frames_{n}steps"] = sample_time(model, device, b, 196, n)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
