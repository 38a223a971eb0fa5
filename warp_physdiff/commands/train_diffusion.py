"""``warp-physdiff train-diffusion``: train the motion denoiser on a corpus folder."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("train-diffusion", help="train the text/action motion denoiser",
                       description="Train the MDM-style denoiser on a corpus folder's HumanML3D features "
                                   "(run embed-captions on the corpus first for text conditioning).")
    p.add_argument("--corpus", required=True, help="corpus folder (index.json, features/, text_emb.npy)")
    p.add_argument("--out", default="runs/diffusion", help="run folder (ckpt.pt, tb/); resumed when present")
    p.add_argument("--steps", type=int, default=60_000, help="total optimisation steps")
    p.add_argument("--batch-size", type=int, default=256, help="windows per step")
    p.add_argument("--lr", type=float, default=2e-4, help="peak learning rate")
    p.add_argument("--warmup-steps", type=int, default=1000, help="linear warmup steps")
    p.add_argument("--ema-decay", type=float, default=0.9995, help="EMA decay of the sampling weights per step")
    p.add_argument("--threads", type=int, default=0, help="torch threads on CPU (0 = torch's default)")
    p.add_argument("--max-minutes", type=float, default=0.0, help="stop and checkpoint after this many minutes")
    p.add_argument("--ckpt-every", type=int, default=5000, help="steps between checkpoints")
    p.add_argument("--val-every", type=int, default=1000, help="steps between validation losses (0 = off)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="training device")
    p.add_argument("--no-amp", action="store_true", help="no bf16 autocast on CUDA")
    p.add_argument("--compile", action="store_true", help="torch.compile the model's forward (CUDA)")
    p.add_argument("--compile-mode", default="default",
                   choices=["default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs"],
                   help="torch.compile mode with --compile (reduce-overhead: CUDA graphs)")
    p.add_argument("--pack-tokens", type=int, default=0,
                   help="pack the windows into rows of this many tokens instead of padding each to 196 frames "
                        "(256 suits the default model; 0 = off)")
    p.add_argument("--canonical-windows", action="store_true",
                   help="train on each window's own features (own floor, first facing and heading edges, as a clip "
                        "starts) instead of rows cut from the clip's features")
    p.add_argument("--facing-sigma", type=float, default=20.0,
                   help="the corpus's heading smoothing in frames (features/meta.json), for --canonical-windows")
    p.add_argument("--clip-start-fraction", type=float, default=0.0,
                   help="fraction of the windows that start at their clip's first frame (the rest uniformly)")
    p.add_argument("--no-text", action="store_true", help="train without text conditioning")
    p.add_argument("--no-actions", action="store_true", help="train without action labels")
    p.add_argument("--layers", type=int, default=8, help="transformer layers")
    p.add_argument("--width", type=int, default=256, help="transformer width")
    p.add_argument("--heads", type=int, default=4, help="attention heads")
    p.add_argument("--ff-width", type=int, default=1024, help="feed-forward width")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bar; a line per validation instead")
    p.add_argument("--init-from", default="", metavar="CHECKPOINT",
                   help="start a new run from this denoiser's weights (ckpt.pt or exported .pt; same "
                        "architecture and action labels), e.g. a fine-tune on a corpus built with newer feature code")
    p.add_argument("--no-resume", action="store_true", help="start afresh even if OUT/ckpt.pt exists")
    p.add_argument("--export", default="", help="after training, write the sampling-only weights file here")
    p.add_argument("--export-dtype", default="float16", choices=["float16", "float32"], help="weights' storage")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..diffusion.checkpoint import export_weights
    from ..diffusion.denoiser import DenoiserConfig
    from ..diffusion.train import TrainConfig, train_denoiser
    from ..fileio import check_writable_folder

    from ..devices import check_torch_device

    check_writable_folder(args.out, "--out")
    if args.device != "auto":
        check_torch_device(args.device, "--device")
    cfg = TrainConfig(
        corpus=args.corpus, out=args.out, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
        warmup_steps=args.warmup_steps, ema_decay=args.ema_decay, cpu_threads=args.threads, max_minutes=args.max_minutes, ckpt_every=args.ckpt_every,
        val_every=args.val_every, device=args.device, amp=not args.no_amp, compile=args.compile,
        compile_mode=args.compile_mode, pack_tokens=args.pack_tokens,
        canonical_windows=args.canonical_windows, facing_sigma=args.facing_sigma,
        clip_start_fraction=args.clip_start_fraction,
        use_text=not args.no_text, use_actions=not args.no_actions, seed=args.seed, resume=not args.no_resume, init_from=args.init_from,
        progress=not args.no_progress,
        denoiser=DenoiserConfig(layers=args.layers, width=args.width, heads=args.heads, ff_width=args.ff_width),
    )
    res = train_denoiser(cfg)
    print(f"step {res.step} ({res.steps_this_run} this run, {res.steps_per_second:.1f} steps/s); "
          f"train mse {res.loss:.4f}, val mse (EMA) {res.val_loss:.4f}; checkpoint {res.checkpoint}")
    if args.export:
        path = export_weights(res.checkpoint, args.export, args.export_dtype)
        print(f"weights: {path} ({path.stat().st_size / 2 ** 20:.1f} MiB)")
    return 0


if __name__ == "__main__":  # ``python -m warp_physdiff.commands.train_diffusion ...``: no other subcommand imported
    import sys

    top = argparse.ArgumentParser(prog="warp-physdiff")
    register(top.add_subparsers(dest="command"))
    ns = top.parse_args(["train-diffusion", *sys.argv[1:]])
    sys.exit(ns.func(ns))
