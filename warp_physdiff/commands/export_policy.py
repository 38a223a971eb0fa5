"""``warp-physdiff export-policy``: the shipping folder of a trained imitation policy."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("export-policy", help="export a trained imitation policy for projection",
                       description="Write the actor weights, observation normaliser, env/sim config and "
                                   "NOTICE.md of a PPO run's latest checkpoint (or one checkpoint folder) "
                                   "to OUT, loadable by PhysicsProjector; with --networks, the checkpoint's "
                                   "networks (policy, value network, normaliser, env config; no optimizer, "
                                   "RNG or env state) as a --policy / --init-from folder.")
    p.add_argument("--run", required=True, help="training run folder, or one checkpoint folder")
    p.add_argument("--out", required=True, help="output folder (e.g. warp_physdiff/assets/imitation)")
    p.add_argument("--networks", action="store_true",
                   help="write the networks folder (a new folder OUT) instead of the shipping folder")
    p.add_argument("--dtype", default="float32", choices=["float32", "float16"], help="weight storage")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..fileio import check_writable_folder
    from ..imitation.export import export_networks, export_policy

    check_writable_folder(args.out, "--out")
    if args.networks:
        if args.dtype != "float32":
            raise ValueError("dtype: --networks keeps the checkpoint's float32 weights; leave --dtype out")
        out = export_networks(args.run, args.out)
    else:
        out = export_policy(args.run, args.out, args.dtype)
    size = sum(f.stat().st_size for f in Path(out).iterdir() if f.is_file())
    print(f"wrote {out} ({size / 1e6:.1f} MB)")
    return 0
