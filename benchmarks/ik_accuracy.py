"""Accuracy and speed of the joints-to-rotations IK (warp_physdiff.motion.ik.ik_from_joints).

Takes motions of a corpus (``prepare-data`` output), computes their 22 HumanML3D joints by
forward kinematics, solves the IK from them (clean, and with Gaussian joint noise) and reports
the mean per-joint position error of the solved motion against the clean joints, and the time of
one batched call on 16 motions x 196 frames.

    python benchmarks/ik_accuracy.py --corpus CORPUS_DIR [--clips 64] [--noise 0.02] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from warp_physdiff.motion import ik
from warp_physdiff.motion.dataset import load_index
from warp_physdiff.motion.motion import Motion, forward_kinematics


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True)
    p.add_argument("--clips", type=int, default=64, help="clips taken (every k-th of the index)")
    p.add_argument("--noise", type=float, default=0.02, help="joint noise standard deviation per axis [m]")
    p.add_argument("--frames", type=int, default=196)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--iterations", type=int, nargs="*", default=[0, 3])
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = torch's default)")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    index = load_index(args.corpus)
    clips = [c for c in index["clips"] if not c["mirrored"]]
    step = max(1, len(clips) // args.clips)
    chosen = clips[::step][: args.clips]
    rng = np.random.default_rng(0)
    joints = []
    for c in chosen:
        m = Motion.load(f"{args.corpus}/{c['motion']}")
        joints.append(m.joints[:, :22])
    for iters in args.iterations:
        cfg = ik.IKConfig(iterations=iters)
        for noise in (0.0, args.noise):
            errs = []
            for j in joints:
                noisy = j + rng.normal(scale=noise, size=j.shape) if noise > 0 else j
                root, q = ik.ik_from_joints(noisy, config=cfg, device=args.device)
                pos, _ = forward_kinematics(root, q)
                errs.append(np.linalg.norm(pos[:, :22] - j, axis=-1).mean())
            print(f"iterations={iters} noise={noise * 100:.0f} cm: mean joint error over {len(joints)} clips "
                  f"{np.mean(errs) * 1e3:.2f} mm (worst clip {np.max(errs) * 1e3:.2f} mm)")
    # timing: batch x frames, float32 like a sampler's x0
    x = np.stack([np.resize(j, (args.frames, 22, 3)) for j in (joints * args.batch)[: args.batch]])
    xt = torch.as_tensor(x, dtype=torch.float32, device=args.device)
    for iters in args.iterations:
        cfg = ik.IKConfig(iterations=iters)
        ik.ik_from_joints(xt, config=cfg)  # warm-up
        if args.device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        reps = 5
        for _ in range(reps):
            ik.ik_from_joints(xt, config=cfg)
        if args.device.startswith("cuda"):
            torch.cuda.synchronize()
        dt = (time.perf_counter() - t0) / reps
        print(f"iterations={iters}: {args.batch} motions x {args.frames} frames on {args.device} "
              f"({torch.get_num_threads()} threads): {dt * 1e3:.1f} ms per call")


if __name__ == "__main__":
    main()
