"""Where a policy's training episodes end in a fall: the clips whose start segments the
failure-weighted episode starts (``ImitationEnvConfig.hard_start_share``) would draw from.

Usage:
    python benchmarks/hard_start_targets.py --pack train.npz [--policy DIR] [--envs 512] [--steps 1500]

Runs the policy (stochastic actions, as in training) in the imitation env with training's
episode starts (uniform; the hard-start share is set to 1e-9 so that the segment counts are kept
but no start is drawn from them) and prints, per clip, the decayed terminations and episode ends
counted at its start segments (half-life ``hard_start_half_life`` env steps), largest first.
``--pack``: ``warp-physdiff pack-motions --corpus CORPUS --split train --exclude-mirrored --out F``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np
import torch

from warp_physdiff.imitation.env import ImitationEnv
from warp_physdiff.imitation.evaluation import load_policy
from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.library import MotionLibrary, load_motion_pack


def clip_failures(motions, policy, num_envs: int, steps: int, seed: int = 1, device: str = "cpu") -> list[dict]:
    """Per clip with at least one counted termination: name, decayed terminations and episode
    ends at its start segments after ``steps`` env steps of ``num_envs`` envs; largest first."""
    model, cfg, _ = load_policy(policy)
    cfg = dataclasses.replace(cfg, hard_start_share=1e-9, seed=seed)
    env = ImitationEnv(MotionLibrary(motions, device=device), num_envs=num_envs, config=cfg, device=device)
    gen = torch.Generator(device=device).manual_seed(seed)
    obs = env.reset()
    with torch.no_grad():
        for _ in range(steps):
            obs = env.step(model.act(obs, deterministic=False, generator=gen))[0]
    seg = env.start_segments
    terms, ends = env.segment_terminations.cpu().numpy(), env.segment_ends.cpu().numpy()
    rows = {}
    for s in np.flatnonzero(terms > 0):
        r = rows.setdefault(int(seg.clip[s]), {"clip": motions[int(seg.clip[s])].name, "terminations": 0.0, "ends": 0.0})
        r["terminations"] += float(terms[s])
        r["ends"] += float(ends[s])
    out = sorted(rows.values(), key=lambda r: -r["terminations"])
    return [dict(r, total_terminations=float(terms.sum()), total_ends=float(ends.sum())) for r in out]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pack", required=True, help="motion pack .npz (pack-motions)")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help="policy folder (default: the shipped one)")
    p.add_argument("--envs", type=int, default=512)
    p.add_argument("--steps", type=int, default=1500, help="env steps (30 Hz)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=2, help="CPU threads of torch")
    args = p.parse_args(argv)
    if args.envs < 1 or args.steps < 1:
        p.error("--envs, --steps: expected positive integers")
    torch.set_num_threads(args.threads)
    motions = load_motion_pack(args.pack)
    t0 = time.perf_counter()
    rows = clip_failures(motions, args.policy, args.envs, args.steps, args.seed)
    total_t = rows[0]["total_terminations"] if rows else 0.0
    total_e = rows[0]["total_ends"] if rows else float("nan")
    print(f"{len(motions)} clips, {args.envs} envs x {args.steps} steps in {time.perf_counter() - t0:.0f} s; "
          f"decayed counts: {total_t:.1f} terminations of {total_e:.1f} episode ends"
          + ("" if rows else "; no termination"))
    if rows:
        print("\n| clip | terminations | episode ends | rate | share of all terminations |\n|---|---:|---:|---:|---:|")
        for r in rows:
            print(f"| {r['clip']} | {r['terminations']:.1f} | {r['ends']:.1f} | {r['terminations'] / max(r['ends'], 1e-9):.2f} | "
                  f"{r['terminations'] / total_t:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
