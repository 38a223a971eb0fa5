"""``warp-physdiff pack-motions``: one split of a corpus as one compact motion pack (.npz)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("pack-motions", help="write one corpus split as a compact motion pack (.npz)",
                       description="Write the motions of one corpus split to a single .npz (root float32, "
                                   "rotations float16) that train-imitation --corpus accepts.")
    p.add_argument("--corpus", required=True, help="corpus folder (index.json, motions/)")
    p.add_argument("--split", default="train", help="train, val, test or all (default train)")
    p.add_argument("--out", required=True, help="output file (.npz)")
    p.add_argument("--exclude-mirrored", action="store_true", help="leave out the mirrored copies")
    p.add_argument("--max-clips", type=int, default=None, help="only the first N clips")
    p.set_defaults(func=run)


def run(a: argparse.Namespace) -> int:
    from ..fileio import check_writable_file
    from ..imitation.library import load_corpus_motions, save_motion_pack

    check_writable_file(a.out, (".npz",), "--out")
    motions = load_corpus_motions(a.corpus, a.split, a.max_clips, exclude_mirrored=a.exclude_mirrored)
    path = save_motion_pack(motions, a.out)
    frames = sum(m.num_frames for m in motions)
    print(f"{len(motions)} clips, {frames} frames -> {path} ({path.stat().st_size / 2**20:.1f} MiB)")
    return 0
