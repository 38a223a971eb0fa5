"""``warp-physdiff evaluate``: the text-to-motion and action-to-motion quality tables."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="FID, R-Precision, MM-Dist, Diversity, Accuracy tables",
                       description="Score real motions (and controls) or generated motions with the trained "
                                   "evaluator. Each --motions file is one repetition of one generation over the "
                                   "split (a Motion batch from save_motions or a feature batch, with "
                                   "meta caption/content).")
    p.add_argument("--corpus", required=True, help="corpus folder holding the real motions (index.json, features/)")
    p.add_argument("--split", default="test", choices=["train", "val", "test"], help="real motions to compare with")
    p.add_argument("--motions", nargs="*", default=[], metavar="GEN.npz", help="generated motions, one file per repetition")
    p.add_argument("--name", default="generated", help="row name of the generated motions")
    p.add_argument("--evaluator", default=None, help="evaluator folder (default: the shipped weights)")
    p.add_argument("--repeats", type=int, default=None, help="repetitions per row (default: ProtocolConfig)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--no-controls", action="store_true", help="leave out the real row and its noised/shuffled controls")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--skip-feature-check", action="store_true",
                   help="score even if the corpus's feature mean/std differ from the evaluator's")
    p.add_argument("--json", default=None, metavar="OUT.json", help="also write the tables as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import torch

    from ..metrics.data import load_corpus_features, load_normalization
    from ..metrics.evaluation import ProtocolConfig, evaluate_tables, load_generated
    from ..fileio import check_writable_file
    from ..metrics.evaluator import Evaluator

    if args.json:
        check_writable_file(args.json, (".json",), "--json")
    if args.threads < 1:
        raise ValueError(f"--threads: expected a positive integer, got {args.threads}")
    torch.set_num_threads(args.threads)
    config = ProtocolConfig(seed=args.seed)
    if args.repeats is not None:
        config.repeats = args.repeats
    if args.no_controls and not args.motions:
        raise ValueError("--no-controls: expected --motions as well (nothing would be scored)")
    evaluator = Evaluator.load(args.evaluator)
    if not args.skip_feature_check:
        evaluator.check_normalization(*load_normalization(args.corpus))
    reference = load_corpus_features(args.corpus, args.split)
    generated = {args.name: [load_generated(p) for p in args.motions]} if args.motions else None
    text, action = evaluate_tables(evaluator, reference, generated, config, controls=not args.no_controls)
    print(text.to_markdown())
    if action.rows:
        print(action.to_markdown())
    if args.json:
        Path(args.json).write_text(json.dumps({"text_to_motion": text.to_dict(), "action_to_motion": action.to_dict()},
                                              indent=1) + "\n")
    return 0
