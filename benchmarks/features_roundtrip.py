"""Round trip joints -> HumanML3D features -> joints over a prepared corpus, and feature speed.

Usage:
    python benchmarks/features_roundtrip.py --corpus DIR [--limit N]

For every clip: resample the 30 fps motion to 20 fps, make features (float64), store them as
float32 like `prepare-features` does, recover the joints with the torch `recover_from_ric`, map
them back to the world with the clip's canonical frame, and compare with the motion's joints.
Prints the largest and the mean joint error [mm], the largest error of the joints of
`features_to_motion` (forward kinematics) against the recovered ones, and the time per clip.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from warp_physdiff.motion import humanml3d as h
from warp_physdiff.motion.motion import Motion


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", required=True, help="corpus folder with index.json")
    ap.add_argument("--limit", type=int, default=None, help="only the first N clips")
    args = ap.parse_args(argv)
    root = Path(args.corpus)
    clips = json.loads((root / "index.json").read_text())["clips"][: args.limit]
    worst, worst_id, errs, t_feat, t_rec, rows = 0.0, "", [], 0.0, 0.0, 0
    worst_motion = 0.0
    for c in clips:
        m20 = h.resample_motion(Motion.load(root / c["motion"]), 20.0)
        if m20.num_frames < 2:
            continue
        t0 = time.perf_counter()
        f, canon = h.joints_to_features(m20.joints, m20.joint_quat)
        t1 = time.perf_counter()
        rec = h.recover_from_ric(torch.as_tensor(f.astype(np.float32)))
        t2 = time.perf_counter()
        t_feat += t1 - t0
        t_rec += t2 - t1
        rows += f.shape[0]
        err = np.linalg.norm(canon.to_world(rec.double().numpy()) - m20.joints[:-1, :22], axis=-1)
        errs.append(err.mean())
        if err.max() > worst:
            worst, worst_id = float(err.max()), c["id"]
        # features -> Motion (Kabsch root, 6D rotations) -> FK, against the recovered joints
        mo = h.features_to_motion(f.astype(np.float32), sole_offset=canon.floor)
        canon_joints = h.features_to_joints(f.astype(np.float32), sole_offset=canon.floor)
        worst_motion = max(worst_motion, float(np.linalg.norm(mo.joints[:, :22] - canon_joints, axis=-1).max()))
    print(f"{len(errs)} clips, {rows} feature rows at 20 fps")
    print(f"round trip (float32 features): max joint error {worst * 1000:.4f} mm ({worst_id}), "
          f"mean {np.mean(errs) * 1000:.4f} mm")
    print(f"features_to_motion: max FK joint error against recover_from_ric {worst_motion * 1000:.4f} mm")
    print(f"joints_to_features {t_feat / len(errs) * 1000:.2f} ms per clip, "
          f"recover_from_ric (torch, CPU, one clip) {t_rec / len(errs) * 1000:.2f} ms per clip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
