"""``warp-physdiff imitate``: track one motion with the imitation policy and save the simulation."""

from __future__ import annotations

import argparse

__all__ = ["register", "policy_argument"]


def policy_argument(value: str | None):
    """The ``--policy`` value as :func:`~warp_physdiff.imitation.evaluation.load_policy` takes it:
    a policy folder (exported, checkpoint or run), ``zero`` (zero actions: PD on the reference, no
    wrench) or, when not given, the policy shipped in ``warp_physdiff/assets/imitation``."""
    from pathlib import Path

    from ..imitation.export import SHIPPED_POLICY

    if value is None:
        return Path(SHIPPED_POLICY)
    if value == "zero":
        return None
    return Path(value)


def register(sub) -> None:
    p = sub.add_parser("imitate", help="track a motion with the imitation policy in the simulator",
                       description="Simulate the humanoid tracking one motion (a Motion .npz, or a BVH file "
                                   "retargeted onto SMPL) and write SIM.npz: the simulated Motion, the "
                                   "reference joints (ref_joints), the success flag and per-frame errors.")
    p.add_argument("--motion", required=True, metavar="FILE", help="reference motion (.npz Motion or .bvh)")
    p.add_argument("--out", required=True, metavar="SIM.npz", help="output file")
    p.add_argument("--policy", default=None, metavar="DIR",
                   help="policy folder (exported, PPO checkpoint or run), or 'zero' for zero actions (default: the shipped policy)")
    p.add_argument("--device", default="cpu", help="Warp device: cpu, cuda:0 (default cpu)")
    p.add_argument("--no-residual", action="store_true", help="zero the policy's residual root wrench")
    p.set_defaults(func=run)


def run(a: argparse.Namespace) -> int:
    import torch

    from ..imitation.evaluation import ImitationEvalConfig, imitate, load_motion_file, result_metrics, save_imitation

    from ..fileio import check_writable_file

    check_writable_file(a.out, (".npz",), "--out")
    if a.device == "cpu":
        torch.set_num_threads(1)  # small tensor ops are much faster on one thread
    motion = load_motion_file(a.motion)
    res = imitate([motion], policy_argument(a.policy), a.device, ImitationEvalConfig(residual=not a.no_residual))
    path = save_imitation(res, 0, a.out)
    r = result_metrics(res).mean()
    print(f"{path}: {motion.num_frames} frames, success {bool(res.success[0])}, "
          f"global MPJPE {r['mpjpe_g']:.1f} mm, root-relative {r['mpjpe_l']:.1f} mm, "
          f"residual force {r['residual_force']:.1f} N")
    return 0
