"""Validation x0 MSE of denoiser weights files on one corpus, on the same windows, timesteps and noise.

The training log's validation MSE is measured on a run's own fixed batch (its batch size, its
device's random stream, its pack's normalisation), so runs of another batch size, device or pack
are not comparable through it. This script scores every weights file given on the same val windows
of one corpus or pack (CPU generator, ``--windows`` windows per seed, timesteps spread evenly over
the schedule, seeds ``--seed .. --seed + repeats - 1``), each model in its own normalisation (the
task it was trained for), and reports the error twice: in the model's own normalised units and in
the corpus's (its train-split std), whole and per part of the feature frame (root, ric, rot6d,
local_vel, foot_contact). A model whose statistics are off the corpus's shows it in the second.

    python benchmarks/diffusion_val.py --corpus PACK_OR_CORPUS --weights A.pt B.pt [--windows 256 --repeats 2]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from warp_physdiff.diffusion import (DiffusionScheduler, TrainConfig, WindowBatcher, load_corpus, load_denoiser,
                                     validation_batch, validation_prediction)
from warp_physdiff.motion.humanml3d import FEATURE_SLICES


def score(weights: str, corpus: str, windows: int, seeds: list[int], stats: str = "own",
          canonical: bool = False) -> dict:
    """Mean val MSE of one weights file over the seeds: ``own``, ``corpus`` and ``corpus_<part>``.

    ``canonical`` scores on each window's own features (``WindowBatcher(canonical=True)``, the
    windows of a ``--canonical-windows`` run) instead of rows cut from the clips' features.

    ``stats="own"`` normalises the model's input with its stored mean/std (as sampling does);
    ``"corpus"`` with the corpus's train-split mean/std instead (what a fine-tune from these weights
    on this corpus starts from).
    """
    if stats not in ("own", "corpus"):
        raise ValueError(f"stats: expected 'own' or 'corpus', got {stats!r}")
    bundle = load_denoiser(weights)
    arch = bundle.model.config
    use_text, use_actions = arch.text_dim > 0, arch.num_actions > 0
    val = load_corpus(corpus, "val", require_text=use_text)
    train = load_corpus(corpus, "train", require_text=False)
    if use_actions and list(bundle.actions) != list(val.action_names):
        raise ValueError(f"weights: {weights} was trained on other action labels than the corpus {corpus}")
    if bundle.mean.shape != train.mean.shape:
        raise ValueError(f"weights: {weights} has {bundle.mean.shape[0]} features, the corpus {train.mean.shape[0]}")
    if stats == "corpus":
        bundle.mean, bundle.std = train.mean, train.std
    val.mean, val.std = bundle.mean, bundle.std
    batcher = WindowBatcher(val, arch.max_frames, TrainConfig().min_frames, "cpu", use_text, use_actions,
                            canonical=canonical)
    scheduler = DiffusionScheduler(bundle.scheduler_config)
    # Errors of the model's normalised units re-expressed in the corpus's: (pred - x0) * std_model / std_corpus.
    scale = torch.from_numpy(bundle.std / train.std).float()
    sums: dict[str, list[float]] = {}
    for seed in seeds:
        batch = validation_batch(batcher, windows, scheduler.num_train_timesteps, seed=seed)
        x0, mask = batch[0], batch[1]
        err = validation_prediction(bundle.model, scheduler, batch) - x0
        m = mask[..., None].float()
        frames = m.sum()
        parts = {"own": err, "corpus": err * scale}
        for name, sl in FEATURE_SLICES.items():
            parts[f"corpus_{name}"] = (err * scale)[..., sl]
        for name, e in parts.items():
            value = float((e.square() * m).sum() / (frames * e.shape[-1]))
            sums.setdefault(name, []).append(value)
    return {k: float(np.mean(v)) for k, v in sums.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder (with text_emb) or pack (.npz)")
    p.add_argument("--weights", nargs="+", required=True, help="denoiser .pt files (exported or training checkpoints)")
    p.add_argument("--windows", type=int, default=256, help="val windows per seed")
    p.add_argument("--repeats", type=int, default=2, help="seeds (window draws)")
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--corpus-stats", action="store_true",
                   help="also score each file with the corpus's normalisation in place of its own")
    p.add_argument("--canonical-windows", action="store_true",
                   help="score on each window's own features (as a --canonical-windows run trains) instead of "
                        "rows cut from the clips' features")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    p.add_argument("--json", default="", help="write the rows as JSON too")
    args = p.parse_args()
    if args.windows < 1 or args.repeats < 1:
        raise SystemExit("--windows and --repeats: expected positive integers")
    if args.threads:
        torch.set_num_threads(args.threads)
    seeds = [args.seed + i for i in range(args.repeats)]
    rows = {}
    for w in args.weights:
        rows[w] = score(w, args.corpus, args.windows, seeds, canonical=args.canonical_windows)
        if args.corpus_stats:
            rows[f"{w}, corpus statistics"] = score(w, args.corpus, args.windows, seeds, stats="corpus",
                                                    canonical=args.canonical_windows)
    parts = [f"corpus_{k}" for k in FEATURE_SLICES]
    kind = "canonical windows" if args.canonical_windows else "windows"
    print(f"val x0 MSE, {args.windows} {kind} x {args.repeats} seeds of {args.corpus}")
    print("| weights | own units | corpus units | " + " | ".join(k[len("corpus_"):] for k in parts) + " |")
    print("|---|---:|---:|" + "---:|" * len(parts))
    for w, r in rows.items():
        print(f"| {w} | {r['own']:.4f} | {r['corpus']:.4f} | " + " | ".join(f"{r[k]:.4f}" for k in parts) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"corpus": args.corpus, "windows": args.windows, "seeds": seeds, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
