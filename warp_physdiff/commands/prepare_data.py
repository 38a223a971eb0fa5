"""``warp-physdiff prepare-data``: build the motion corpus (SMPL motions at 30 fps, splits, captions, 20 fps features)."""

from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

from ..motion.dataset import CorpusConfig, prepare_corpus

_REPO = Path(__file__).resolve().parents[2]


def _default_data() -> Path:
    """``$WARP_PHYSDIFF_SHARED/data`` if set (as the test suite reads it), else ``../shared/data``."""
    env = os.environ.get("WARP_PHYSDIFF_SHARED")
    return (Path(env) if env else _REPO.parent / "shared") / "data"


def register(sub) -> None:
    d = CorpusConfig()
    p = sub.add_parser("prepare-data", help=__doc__.split(": ", 1)[1],
                       description="Convert Bandai-Namco BVH and DeepMimic clips into a corpus of SMPL motions "
                                   "(see docs/motion.md).")
    p.add_argument("--out", required=True, help="output corpus folder (must not exist unless --overwrite)")
    p.add_argument("--bandai", default=None,
                   help="Bandai-Namco archive (default: ../shared/data/bandai-namco-mocap.tar.xz beside the repo, "
                        "or under $WARP_PHYSDIFF_SHARED/data)")
    p.add_argument("--deepmimic", default=None,
                   help="DeepMimic archive (default: ../shared/data/deepmimic-mocap.tar.xz beside the repo)")
    p.add_argument("--bvh-dir", default=None, help="a folder of BVH files on the Bandai-Namco skeleton "
                                                    "(used instead of the default archives)")
    p.add_argument("--no-bandai", action="store_true", help="skip the Bandai-Namco archive")
    p.add_argument("--no-deepmimic", action="store_true", help="skip the DeepMimic archive")
    p.add_argument("--fps", type=float, default=d.fps, help="frame rate of the corpus motions")
    p.add_argument("--no-mirror", action="store_true", help="do not add mirrored copies")
    p.add_argument("--ik-iterations", type=int, default=d.ik_iterations,
                   help="optimiser iterations after the analytic IK (slower, pulls the legs onto the source)")
    p.add_argument("--ground", choices=("clip", "feet"), default=d.ground,
                   help="vertical placement of each clip: 'clip' (one shift by its lowest body point; the "
                        "shipped corpus) or 'feet' (standing feet on the ground, hands and back lifted clear "
                        "where they rest lower; docs/motion.md)")
    p.add_argument("--deepmimic-ground", choices=("clip", "feet"), default=None,
                   help="the same for the DeepMimic clips alone (default: --ground)")
    p.add_argument("--workers", type=int, default=d.workers, help="worker processes (0 = one per CPU core)")
    p.add_argument("--limit", type=int, default=d.limit, help="only the first N clips of each source (0 = all)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the deterministic splits")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-features", action="store_true",
                   help="skip the 20 fps HumanML3D features (warp-physdiff prepare-features adds them later)")
    p.set_defaults(func=run)


def _raise_exit(signum, frame):
    raise SystemExit(128 + signum)


def run(args: argparse.Namespace) -> int:
    from ..fileio import check_writable_folder

    check_writable_folder(args.out, "--out")
    bandai, deepmimic = args.bandai, args.deepmimic
    if args.bvh_dir is None:
        if bandai is None and not args.no_bandai:
            bandai = str(_default_data() / "bandai-namco-mocap.tar.xz")
        if deepmimic is None and not args.no_deepmimic:
            deepmimic = str(_default_data() / "deepmimic-mocap.tar.xz")
    cfg = CorpusConfig(out=args.out, bandai=None if args.no_bandai else bandai,
                       deepmimic=None if args.no_deepmimic else deepmimic, bvh_dir=args.bvh_dir, fps=args.fps,
                       mirror=not args.no_mirror, ik_iterations=args.ik_iterations, ground=args.ground,
                       deepmimic_ground=args.deepmimic_ground, workers=args.workers,
                       limit=args.limit, seed=args.seed, overwrite=args.overwrite, progress=not args.no_progress,
                       features=not args.no_features)
    # a terminated build (SIGTERM) unwinds like an error, so its temporary folder is removed
    previous = signal.signal(signal.SIGTERM, _raise_exit)
    try:
        out = prepare_corpus(cfg)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print((out / "stats.md").read_text().split("## split x source")[0].strip())
    print(f"wrote {out}")
    return 0
