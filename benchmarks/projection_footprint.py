"""What one physics projection does to real motion, feature group by feature group.

Real test-split clips (``--num`` of them, the first ``--seconds`` of each, drawn with ``--seed``)
are projected once with the shipped policy, exactly as the sampler's hook does it
(:meth:`PhysDiffSampler.project_features`: features -> IK motion -> 30 fps -> simulated -> 20 fps
-> features). For each HumanML3D feature group the table gives the mean absolute difference from
the real features in units of the group's per-channel standard deviation over the same clips
(channels constant over the clips are left out), for the projection and for the IK round trip
alone (features -> IK motion -> features, no simulation): the part of the projection's footprint
that is the simulation's. A second table splits the root-height feature into the world heights
it comes from (pelvis, the lowest ankle / foot joint) and the clip's floor (HumanML3D's floor:
the lowest joint over the clip). Markdown tables on stdout.

    python benchmarks/projection_footprint.py --corpus CORPUS              # 64 clips of 3 s, ~1 min on 2 CPU cores
"""

from __future__ import annotations

import argparse

import numpy as np

from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.projector import PhysicsProjector
from warp_physdiff.metrics.data import load_corpus_features
from warp_physdiff.motion import humanml3d
from warp_physdiff.motion.motion import forward_kinematics
from warp_physdiff.physdiff import (DEFAULT_SOLE_OFFSET, PhysDiffConfig, PhysDiffSampler, features_to_ik_motions,
                                    motions_to_features)

FEET = (7, 8, 10, 11)
"""SMPL indices of the ankles and feet"""


def group_differences(real: np.ndarray, other: np.ndarray) -> dict[str, float]:
    """Mean |other - real| / std(real) per feature group of (N, 263) rows; constant channels left out."""
    std = real.std(0)
    out = {}
    for name, sl in humanml3d.FEATURE_SLICES.items():
        keep = std[sl] > 1e-6
        d = np.abs(other[:, sl] - real[:, sl])[:, keep] / std[sl][keep]
        out[name] = float(d.mean()) if d.size else float("nan")
    return out


def heights(motions, lengths) -> dict[str, np.ndarray]:
    """World (Z up) pelvis height, lowest ankle / foot joint per frame, and each clip's floor [m]."""
    pel, low, floor = [], [], []
    for m, n in zip(motions, lengths):
        j, _ = forward_kinematics(m.root_pos[:n], m.joint_quat[:n], m.offsets)
        pel.append(j[:, 0, 2])
        low.append(j[:, FEET, 2].min(1))
        floor.append(j[:, :humanml3d.NUM_JOINTS, 2].min())
    return {"pelvis": np.concatenate(pel), "lowest foot": np.concatenate(low), "floor": np.asarray(floor)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder with features/ (prepare-data + prepare-features)")
    p.add_argument("--num", type=int, default=64, help="test clips")
    p.add_argument("--seconds", type=float, default=3.0, help="length of each clip [s] (shorter clips are left out)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    if args.num < 1 or args.seconds <= 0:
        raise SystemExit("--num: expected at least 1 clip; --seconds: expected a positive length")

    ref = load_corpus_features(args.corpus, "test")
    rows = int(round(args.seconds * 20))
    pool = [i for i in range(len(ref.features)) if len(ref.features[i]) >= rows]
    idx = np.random.default_rng(args.seed).permutation(pool)[:args.num]
    real = [ref.features[i][:rows].astype(np.float64) for i in idx]
    sampler = PhysDiffSampler(MotionGenerator.from_checkpoint(None, device="cpu"),
                              PhysicsProjector(args.policy or SHIPPED_POLICY, device="cpu"), PhysDiffConfig(progress=False))
    sim, sim_feats, ok, _ = sampler.project_features(real)
    kin = features_to_ik_motions(real, 20.0, sampler.projector.body.offsets, DEFAULT_SOLE_OFFSET)
    kin_feats = motions_to_features(kin, [len(r) for r in real])

    R = np.concatenate(real)
    d_sim = group_differences(R, np.concatenate(sim_feats).astype(np.float64))
    d_kin = group_differences(R, np.concatenate(kin_feats).astype(np.float64))
    print(f"{len(real)} real test clips of {rows} rows (20 fps); projection ok {ok.mean():.2f}\n")
    print("| feature group | projected: mean abs diff / std | IK round trip alone |")
    print("|---|---:|---:|")
    for name in humanml3d.FEATURE_SLICES:
        print(f"| {name} | {d_sim[name]:.3f} | {d_kin[name]:.3f} |")

    hk, hs = heights(kin, [len(r) for r in real]), heights(sim, [len(r) for r in real])
    feat_dh = np.concatenate([s[:, 3] - r[:, 3] for s, r in zip(sim_feats, real)])
    print("\n| height [mm] | real (IK motion) | projected | projected - real |")
    print("|---|---:|---:|---:|")
    for k in ("pelvis", "lowest foot", "floor"):
        a, b = np.median(hk[k]) * 1e3, np.median(hs[k]) * 1e3
        print(f"| {k} (median) | {a:.1f} | {b:.1f} | {b - a:+.1f} |")
    print(f"| root-height feature, projected - real (median over frames) | | | {np.median(feat_dh) * 1e3:+.1f} |")


if __name__ == "__main__":
    main()
