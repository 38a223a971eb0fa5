"""``warp-physdiff train-evaluator``: train the motion-quality evaluator on a corpus."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("train-evaluator", help="train the text-motion evaluator and action classifier",
                       description="Train the text-motion co-embedding and the content classifier on a corpus's "
                                   "train split (epochs picked on val) and save the weights.")
    p.add_argument("--corpus", required=True, help="corpus folder (index.json, features/ from prepare-features)")
    p.add_argument("--out", default=None, help="output folder (default: the package's shipped weights folder)")
    p.add_argument("--epochs", type=int, default=None, help="training epochs (default: TrainEvaluatorConfig)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--log-dir", default=None, help="TensorBoard log folder")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: small networks train fastest on one thread)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    import torch

    from ..fileio import check_writable_folder
    from ..metrics.evaluator import TrainEvaluatorConfig, default_evaluator_dir, train_evaluator_on_corpus

    if args.threads < 1:
        raise ValueError(f"--threads: expected a positive integer, got {args.threads}")
    torch.set_num_threads(args.threads)
    cfg = TrainEvaluatorConfig(seed=args.seed, log_dir=args.log_dir)
    if args.epochs is not None:
        cfg.epochs = args.epochs
    out = args.out if args.out is not None else default_evaluator_dir()
    check_writable_folder(out, "--out")
    ev = train_evaluator_on_corpus(args.corpus, out, train_config=cfg)
    print(json.dumps(ev.info, indent=1))
    print(f"saved evaluator to {out}")
    return 0
