"""``warp-physdiff export-usd``: write motions (.npz) as a UsdSkel animation (.usda / .usdc)."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "export-usd",
        help="write motions (.npz) as an OpenUSD skeletal animation",
        description="Write every motion of the given .npz files (a batch file gives several) to one USD "
                    "file, each under its own SkelRoot, side by side along +Y.",
    )
    p.add_argument("motions", nargs="+", metavar="MOTION.npz", help="motion files written by Motion.save "
                   "or save_motions")
    p.add_argument("--out", required=True, metavar="FILE.usda", help="output file: .usda (text), .usdc or .usd")
    p.add_argument("--spacing", type=float, default=1.0, help="metres between motions along +Y (0 overlays them)")
    p.add_argument("--no-meshes", action="store_true", help="skeletons only, without the body's geometry")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..export.usd import UsdExportOptions, export_usd
    from ..export.usd import USD_SUFFIXES
    from ..fileio import check_writable_file
    from ..motion.motion import load_motions

    check_writable_file(args.out, USD_SUFFIXES, "--out")
    motions = [m for path in args.motions for m in load_motions(path)]
    out = export_usd(motions, args.out, UsdExportOptions(spacing=args.spacing, meshes=not args.no_meshes))
    print(f"wrote {len(motions)} motion(s) to {out}")
    return 0
