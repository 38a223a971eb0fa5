"""``warp-physdiff sample-diffusion``: generate HumanML3D feature sequences from text or action names."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("sample-diffusion", help="generate motion features with the kinematic denoiser",
                       description="Sample one motion per --text / --action prompt (each may be repeated) and "
                                   "write OUT/sample_NN.npy, raw (L, 263) HumanML3D features at 20 fps, and "
                                   "OUT/prompts.json.")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--text", action="append", default=[], help="a text prompt (repeatable)")
    p.add_argument("--action", action="append", default=[], help="an action name (repeatable)")
    p.add_argument("--seconds", type=float, default=4.0, help="length of every motion [s]")
    p.add_argument("--guidance", type=float, default=2.5, help="classifier-free guidance scale")
    p.add_argument("--steps", type=int, default=50, help="sampling steps")
    p.add_argument("--method", default="ddpm", choices=["ddpm", "ddim"], help="reverse step")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise")
    p.add_argument("--device", default="cpu", help="torch device")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from ..diffusion.pipeline import MotionGenerator
    from ..fileio import check_writable_folder

    from ..devices import check_torch_device

    check_writable_folder(args.out, "--out")
    check_torch_device(args.device, "--device")
    if not args.text and not args.action:
        raise ValueError("--text/--action: give at least one prompt")
    if args.text and args.action:
        raise ValueError("--text/--action: give text prompts or action names, not both in one call")
    gen = MotionGenerator.from_checkpoint(args.weights or None, device=args.device)
    n = len(args.text or args.action)
    frames = int(round(args.seconds * gen.fps))
    feats = gen.generate([frames] * n, texts=args.text or None, actions=args.action or None,
                         guidance_scale=args.guidance, num_inference_steps=args.steps, method=args.method,
                         seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(feats):
        np.save(out / f"sample_{i:02d}.npy", f)
    prompts = [{"file": f"sample_{i:02d}.npy", "text": t, "action": a, "frames": frames, "fps": gen.fps}
               for i, (t, a) in enumerate(zip(args.text or [None] * n, args.action or [None] * n))]
    (out / "prompts.json").write_text(json.dumps(prompts, indent=1))
    print(f"wrote {n} motions of {frames} frames to {out}")
    return 0
