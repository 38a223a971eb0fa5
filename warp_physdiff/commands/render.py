"""``warp-physdiff render MOTION.npz --out FILE.gif``: a matplotlib preview (GIF, or one PNG frame)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "render",
        help="preview a motion .npz as an animated GIF (or one frame as PNG)",
        description="Draw a Motion .npz on a ground grid, feet in contact in red. --out FILE.gif "
        "animates it; --out FILE.png draws the frame given by --frame.",
    )
    p.add_argument("motion", metavar="MOTION.npz", help="a Motion file (Motion.save or save_motions)")
    p.add_argument("--out", required=True, metavar="FILE", help="output file ending in .gif or .png")
    p.add_argument("--sample", type=int, default=0, help="which motion of a batch file (default 0)")
    p.add_argument("--frame", type=int, default=0, help="frame drawn into a .png (default 0)")
    p.add_argument("--style", choices=("capsules", "skeleton"), default="capsules", help="drawing style")
    p.add_argument("--fps", type=float, default=None, help="GIF frame rate [Hz] (default: the motion's, at most 15)")
    p.add_argument("--dpi", type=int, default=80, help="dots per inch (the figure is 4 x 4 inches)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..export.render import RenderConfig, render_frame, render_gif
    from ..fileio import check_writable_file
    from ..motion.motion import load_motions

    check_writable_file(args.out, (".gif", ".png"), "--out")
    motions = load_motions(args.motion)
    if not 0 <= args.sample < len(motions):
        raise ValueError(f"--sample: expected an index in [0, {len(motions)}), got {args.sample}")
    motion = motions[args.sample]
    cfg = RenderConfig(style=args.style, fps=args.fps, dpi=args.dpi)
    out = args.out
    if out.lower().endswith(".gif"):
        path = render_gif(motion, out, cfg)
    elif out.lower().endswith(".png"):
        path = render_frame(motion, out, args.frame, cfg)
    else:
        raise ValueError(f"--out: expected a file name ending in .gif or .png, got {out!r}")
    print(f"wrote {path}")
    return 0
