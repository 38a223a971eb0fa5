"""``warp-physdiff export-mjcf``: write the humanoid (default, resized, or from an SMPL file) as MuJoCo XML."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "export-mjcf",
        help="write the humanoid as MuJoCo XML",
        description="Write the simulated humanoid as MJCF: the default SMPL mean-shape body, resized by "
                    "--height or --scale, or the body of a user's SMPL model file for given betas.",
    )
    p.add_argument("--out", required=True, metavar="FILE.xml", help="output MJCF file")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--height", type=float, default=None, help="standing height [m] (sets the uniform scale)")
    size.add_argument("--scale", type=float, default=1.0, help="uniform scale of every length")
    p.add_argument("--smpl-model", type=Path, default=None, metavar="MODEL.npz",
                   help="SMPL model .npz (v_template, J_regressor, shapedirs, kintree_table)")
    p.add_argument("--betas", type=float, nargs="+", default=None, help="SMPL shape coefficients (with --smpl-model)")
    p.add_argument("--actuators", action="store_true", help="add three motors per ball joint")
    p.add_argument("--joint-limits", action="store_true", help="write ball-joint cone limits")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..body.mjcf import to_mjcf
    from ..body.spec import BodyParams, build_body
    from ..fileio import check_writable_file

    check_writable_file(args.out, (".xml",), "--out")
    if args.betas is not None and args.smpl_model is None:
        raise ValueError("--betas: needs --smpl-model")
    params = BodyParams(scale=args.scale)
    if args.smpl_model is not None:
        from ..body.smpl_file import body_from_smpl

        make = lambda p: body_from_smpl(args.smpl_model, args.betas, params=p)  # noqa: E731
    else:
        make = lambda p: build_body(p)  # noqa: E731
    if args.height is not None:
        if not args.height > 0:
            raise ValueError(f"--height: expected a positive number [m], got {args.height}")
        params = replace(params, scale=args.height / make(replace(params, scale=1.0)).standing_height())
    spec = make(params)
    xml = to_mjcf(spec, actuators=args.actuators, joint_limits=args.joint_limits)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(xml)
    print(f"wrote {out}: {spec.total_mass:.2f} kg, {spec.standing_height():.3f} m tall")
    return 0
