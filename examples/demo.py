"""``make demo``: PhysDiff on the CPU for one prompt, without and with physics.

Samples the same prompt with the same noise twice with the shipped denoiser and the shipped
imitation policy: kinematic diffusion only, then PhysDiff (End 4 Space 1: the x0 prediction of the
last four of 50 steps projected by the policy in the Warp simulator). Prints both rows of physics
metrics [mm] and each sample's projection outcome, and writes the USD stage, the Motion .npz and a
GIF of each under ``out/demo/``.

    python examples/demo.py [--prompt "a person walks forward"] [--seconds 3] [--weights FILE.pt]

``--test`` is a quick check of the wiring (1 s, 8 steps, End 2): with no shipped denoiser weights
it uses an *untrained* small denoiser whose feature statistics are those of a standing pose, and
says so; its motions mean nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from warp_physdiff.body import skeleton
from warp_physdiff.diffusion.checkpoint import DenoiserBundle
from warp_physdiff.diffusion.denoiser import DenoiserConfig, MotionDenoiser
from warp_physdiff.diffusion.pipeline import SHIPPED_WEIGHTS, MotionGenerator
from warp_physdiff.diffusion.scheduler import SchedulerConfig
from warp_physdiff.motion import humanml3d, rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion.ops import place_on_ground
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler, metrics_table, save_result

ROOT = Path(__file__).resolve().parents[1]


def untrained_generator(seed: int = 0) -> MotionGenerator:
    """A small *untrained* action-conditioned denoiser (one label, 'stand') whose feature mean and
    std are those of a standing pose: only for checking the wiring without trained weights."""
    import torch

    torch.manual_seed(seed)
    T = 40
    root = np.zeros((T, 3))
    root[:, 0] = np.linspace(0.0, 0.02, T)  # a slight drift so that velocities are not all zero
    m = Motion(20.0, root, rot.quat_identity((T, skeleton.NUM_JOINTS)), skeleton.REST_OFFSETS)
    m = place_on_ground(m, lowest_height=0.0)
    feats, _ = humanml3d.motion_to_features(m)
    stats = humanml3d.compute_stats([feats])
    cfg = DenoiserConfig(width=32, layers=1, heads=2, ff_width=64, text_dim=0, num_actions=1, max_frames=60)
    model = MotionDenoiser(cfg).eval()
    bundle = DenoiserBundle(model=model, scheduler_config=SchedulerConfig(), actions=["stand"], text_model="",
                            mean=stats.mean.astype(np.float32), std=stats.std.astype(np.float32), fps=20.0)
    return MotionGenerator(bundle)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--prompt", default="a person walks forward", help="text prompt")
    ap.add_argument("--seconds", type=float, default=3.0, help="motion length [s]")
    ap.add_argument("--steps", type=int, default=50, help="sampling steps")
    ap.add_argument("--schedule", default="end4", help="projection schedule of the physics run")
    ap.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    ap.add_argument("--out-dir", default=str(ROOT / "out" / "demo"), help="where USD, npz and GIFs go")
    ap.add_argument("--seed", type=int, default=0, help="seed of the diffusion noise")
    ap.add_argument("--test", action="store_true", help="quick wiring check (1 s, 8 steps, End 2)")
    args = ap.parse_args(argv)
    if args.test:
        args.seconds, args.steps, args.schedule = 1.0, 8, "end2"
    t_start = time.perf_counter()
    texts = actions = None
    if args.weights or SHIPPED_WEIGHTS.is_file():
        gen = MotionGenerator.from_checkpoint(args.weights or None)
        if gen.model.config.text_dim:
            texts = [args.prompt]
        else:
            actions = [gen.bundle.actions[0]]
        source = args.weights or str(SHIPPED_WEIGHTS.relative_to(ROOT))
    elif args.test:
        gen = untrained_generator(args.seed)
        actions = ["stand"]
        source = "an UNTRAINED small denoiser (no shipped weights): wiring check only"
    else:
        print("demo: no shipped denoiser weights in warp_physdiff/assets/diffusion/; pass --weights FILE.pt "
              "(a train-diffusion checkpoint or export)", file=sys.stderr)
        return 2
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    print(f"denoiser: {source}")
    prompt = texts[0] if texts else f"action {actions[0]}"
    print(f"prompt: {prompt!r}, {args.seconds:g} s, {args.steps} steps, seed {args.seed}")
    rows = []
    sampler = None
    for name, schedule in (("kinematic", "none"), ("physdiff", args.schedule)):
        cfg = PhysDiffConfig(schedule=schedule, num_inference_steps=args.steps, progress=not args.test)
        sampler = PhysDiffSampler(gen, sampler.projector if sampler is not None and sampler._projector else None, cfg)
        res = sampler.sample(texts, actions, seconds=args.seconds, seed=args.seed)
        print(f"\n{name} (schedule {res.schedule.name}, projections at steps {res.hook_steps or '-'}), "
              f"{res.timings['total']:.1f} s:")
        print(metrics_table(res))
        files = save_result(res, out / f"{name}.usda", out / f"{name}.npz", out / f"{name}.gif",
                            body=sampler.projector.body)
        for kind, paths in files.items():
            print(f"  {kind}: {', '.join(str(p) for p in paths)}")
        rows.append((name, res))
    print("\n| run | Penetrate | Float | Skate | Phys-Err | time [s] |\n|---|---:|---:|---:|---:|---:|")
    for name, res in rows:
        m = res.metrics.mean()
        print(f"| {name} | {m['Penetrate']:.1f} | {m['Float']:.1f} | {m['Skate']:.1f} | {m['Phys-Err']:.1f} | "
              f"{res.timings['total']:.1f} |")
    print(f"\ndemo done in {time.perf_counter() - t_start:.1f} s; outputs in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
