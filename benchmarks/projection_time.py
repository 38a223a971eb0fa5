"""Time of one physics projection: ``PhysicsProjector.project`` on a batch of motions.

Usage::

    python benchmarks/projection_time.py                         # CPU (and CUDA if present)
    python benchmarks/projection_time.py --device cuda:0 --batch 1 32 256 --frames 196 --fps 20

The policy is the paper-size network with random weights (timing does not depend on training);
motions are synthetic strides of ``--frames`` frames at ``--fps`` (resampled to 30 fps inside).
The first call per batch size is a warm-up (compilation, CUDA graph capture) and is not timed.
"""

from __future__ import annotations

import argparse
import time

import torch
import warp as wp

from warp_physdiff.imitation.observation import observation_dim
from warp_physdiff.imitation.projector import PhysicsProjector, resample_motion
from warp_physdiff.policy import ActorCritic

from env_throughput import synthetic_motions


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", nargs="*", default=None, help="Warp devices (default: cpu, and cuda:0 if present)")
    p.add_argument("--batch", type=int, nargs="*", default=[1, 32], help="motions per call (default 1 32)")
    p.add_argument("--frames", type=int, default=120, help="frames per motion (default 120)")
    p.add_argument("--fps", type=float, default=20.0, help="fps of the motions (default 20, HumanML3D's)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    wp.init()
    devices = a.device or (["cpu"] + (["cuda:0"] if wp.is_cuda_available() else []))
    torch.manual_seed(0)
    policy = ActorCritic(observation_dim(1), 75)
    base = [resample_motion(m, a.fps) for m in synthetic_motions(8, T=int(a.frames * 30 / a.fps) + 1)]
    for dev in devices:
        proj = PhysicsProjector(policy, device=dev)
        for b in a.batch:
            motions = [resample_motion(base[i % len(base)], a.fps, a.frames) for i in range(b)]
            proj.project(motions)  # warm-up
            t0 = time.perf_counter()
            proj.project(motions)
            dt = time.perf_counter() - t0
            print(f"{dev:8s} batch {b:5d}  {a.frames} frames at {a.fps:g} fps  {dt:8.3f} s per projection", flush=True)


if __name__ == "__main__":
    main()
