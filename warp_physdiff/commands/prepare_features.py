"""``warp-physdiff prepare-features --corpus DIR``: HumanML3D features of a prepared corpus."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "prepare-features",
        help="write HumanML3D 263-d features (20 fps), mean/std and meta.json into CORPUS/features",
        description="Write CORPUS/features/<id>.npy (float32, (T20 - 1, 263)), mean.npy and std.npy "
        "(train split) and meta.json for a corpus made by `warp-physdiff prepare-data`.",
    )
    p.add_argument("--corpus", required=True, metavar="DIR", help="corpus folder holding index.json and motions/")
    p.add_argument("--fps", type=float, default=20.0, help="feature frame rate [Hz] (default 20)")
    p.add_argument("--contact-threshold", type=float, default=0.002,
                   help="squared foot displacement per frame below which a foot is in contact [m^2] (default 0.002)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..motion.humanml3d import FeatureConfig, build_corpus_features

    meta = build_corpus_features(args.corpus, FeatureConfig(fps=args.fps, contact_threshold=args.contact_threshold),
                                 progress=not args.no_progress)
    n = len(meta["floor"])
    print(f"wrote features of {n} clips at {meta['fps']} fps, sole_offset {meta['sole_offset']:.4f} m"
          + (f", skipped {len(meta['skipped'])} too short" if meta["skipped"] else ""))
    return 0
