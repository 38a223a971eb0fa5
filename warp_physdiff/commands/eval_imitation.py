"""``warp-physdiff eval-imitation``: imitation metrics of a policy on a corpus split."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("eval-imitation", help="score the imitation policy on a corpus split",
                       description="Imitate every clip of a corpus split at once (one env each) and print "
                                   "success rate, MPJPE, velocity and acceleration errors, residual force "
                                   "and physics metrics; Bandai-Namco and DeepMimic clips in separate rows.")
    p.add_argument("--corpus", required=True, metavar="DIR", help="corpus folder (index.json, motions/)")
    p.add_argument("--split", default="test", choices=("train", "val", "test"), help="split (default test)")
    p.add_argument("--policy", default=None, metavar="DIR",
                   help="policy folder (exported, PPO checkpoint or run), or 'zero' for zero actions (default: the shipped policy)")
    p.add_argument("--device", default="cpu", help="Warp device: cpu, cuda:0 (default cpu)")
    p.add_argument("--no-residual", action="store_true", help="zero the policy's residual root wrench")
    p.add_argument("--both", action="store_true", help="evaluate with and without the residual wrench")
    p.add_argument("--max-clips", type=int, default=None,
                   help="only the first N Bandai-Namco and the first N DeepMimic clips of the split")
    p.add_argument("--include-mirrored", action="store_true", help="also the mirrored copies of the clips")
    p.add_argument("--batch-size", type=int, default=4096, help="clips simulated in parallel (default 4096)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the mean rows as JSON")
    p.set_defaults(func=run)


def run(a: argparse.Namespace) -> int:
    import json

    import torch

    from ..imitation.evaluation import ImitationEvalConfig, evaluate_imitation, format_tables
    from ..fileio import check_writable_file
    from .imitate import policy_argument

    if a.json:
        check_writable_file(a.json, (".json",), "--json")
    if a.device == "cpu":
        torch.set_num_threads(1)  # small tensor ops are much faster on one thread
    policy = policy_argument(a.policy)
    settings = [True, False] if a.both else [not a.no_residual]
    evals = [evaluate_imitation(a.corpus, a.split, policy, a.device,
                                ImitationEvalConfig(residual=r, batch_size=a.batch_size),
                                max_clips=a.max_clips, include_mirrored=a.include_mirrored) for r in settings]
    info = evals[0].info
    print(f"policy {info['policy']} (epoch {info['epoch']}), device {a.device}, split {a.split}, "
          f"wall {sum(e.info['wall_s'] for e in evals):.0f} s")
    print(format_tables(evals))
    for e in evals:
        lost = [c for c in e.per_clip() if not c["success"]]
        if lost:
            shown = ", ".join(f"{c['id']} ({c['failures']})" for c in lost[:20])
            more = f", and {len(lost) - 20} more (--json lists every clip)" if len(lost) > 20 else ""
            print(f"\nresidual {'on' if e.residual else 'off'}: {len(lost)} of {len(e.clips)} clips lost "
                  f"(resets onto the reference): {shown}{more}")
    if a.json:
        out = [{"split": e.split, "residual": e.residual, "info": e.info, "rows": e.rows(), "clips": e.per_clip()} for e in evals]
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0
