"""Check the CUDA-graphed physics projection against the eager one, and time both.

Usage (the package importable, e.g. from PYTHONPATH; needs only torch, numpy, scipy, tqdm,
tensorboard and warp)::

    python3 -P benchmarks/projection_graph_check.py                  # cuda:0, batch 1 and 256, 4 s and 9.8 s
    python3 -P benchmarks/projection_graph_check.py --batch 1 --seconds 9.8 --repeats 5
    python3 -P benchmarks/projection_graph_check.py --observation-kernel   # both modes with the one-launch observation

For each batch size and motion length, ``PhysicsProjector.project_with_info`` runs on the same
synthetic strides (:func:`env_throughput.synthetic_motions`, at ``--fps`` 20 like HumanML3D,
resampled to 30 fps inside) with ``ProjectorConfig(cuda_graph=False)`` (eager: one launch per
kernel and torch op) and ``cuda_graph=True`` (one CUDA graph replay per control step). The
policy is the paper-size network (1024-1024-512) with seeded random weights, acting with its
mean; random weights make the humanoid fail often, so the failure check and the resets onto the
reference run inside the graph too. Each mode is warmed up once (Warp module loading, torch
lazy init; the graphed projector captures its two graphs there and keeps its loop, which the
timed calls restart on the same lengths, as PhysDiff's repeated projections do), then timed
over ``--repeats`` calls, synchronising the device before reading the clock. It prints the
seconds per projection of both modes, the speed-up, the host-side setup inside each projection
(a new loop's reference library, env and first reset, timed once more on its own), the largest
differences of the simulated root positions and joint rotations [m, quaternion components] and
of the joint errors [m] (over the warm-up call, with its captures, and the last timed call, a
restart), and whether the failure frames are equal. Exit code 1 when a difference exceeds
``--tolerance`` or the failure frames differ; 2 without CUDA. ``--device cpu`` runs the
comparison where the option is ignored (a dry run of this script).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_throughput, also under python -P

from env_throughput import synthetic_motions  # noqa: E402

from warp_physdiff.imitation.env import ImitationEnvConfig  # noqa: E402
from warp_physdiff.imitation.observation import observation_dim  # noqa: E402
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig  # noqa: E402
from warp_physdiff.imitation.tracking import SIM_FPS, TrackingLoop  # noqa: E402
from warp_physdiff.motion.motion import Motion  # noqa: E402
from warp_physdiff.motion.ops import resample  # noqa: E402
from warp_physdiff.policy import ActorCritic  # noqa: E402


def motions_of(batch: int, frames: int, fps: float) -> list[Motion]:
    """``batch`` synthetic strides of ``frames`` frames at ``fps`` (8 distinct ones, repeated)."""
    base = synthetic_motions(8, T=int(np.ceil(frames * 30.0 / fps)) + 1)
    return [resample(base[i % 8], fps, frames) for i in range(batch)]


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def compare_projection(device: str, batch: int, frames: int, fps: float = 20.0, repeats: int = 1,
                       hidden: tuple[int, ...] = (1024, 1024, 512), seed: int = 0,
                       observation_kernel: bool = False) -> dict:
    """Eager vs graphed projection of ``batch`` motions of ``frames`` frames: times [s] and differences
    (``observation_kernel``: both with ``ImitationEnvConfig.observation_kernel``)."""
    torch.manual_seed(seed)
    policy = ActorCritic(observation_dim(1), 75, hidden=hidden)
    motions = motions_of(batch, frames, fps)
    out: dict = {"device": device, "batch": batch, "frames": frames, "fps": fps, "repeats": repeats,
                 "observation_kernel": observation_kernel}
    env_config = ImitationEnvConfig(observation_kernel=observation_kernel)
    results = {}
    for graph in (False, True):
        proj = PhysicsProjector(policy, env_config=env_config, device=device, config=ProjectorConfig(cuda_graph=graph))
        first = proj.project_with_info(motions)  # warm-up (graphed: the captures)
        _sync(device)
        t0 = time.perf_counter()
        for _ in range(repeats):
            res = proj.project_with_info(motions)
        _sync(device)
        out["graph_s" if graph else "eager_s"] = (time.perf_counter() - t0) / repeats
        results[graph] = (first, res)
    # the host-side setup inside every projection (reference library, env, first reset), the
    # same in both modes
    sim_in = [resample(m, SIM_FPS) for m in motions]
    _sync(device)
    t0 = time.perf_counter()
    TrackingLoop(sim_in, policy, proj.env_config, proj.body, device)
    _sync(device)
    out["setup_s"] = time.perf_counter() - t0
    pairs = list(zip(results[False], results[True]))  # (eager, graphed): warm-up call, last timed call
    out["root_pos"] = max(float(np.abs(a.root_pos - b.root_pos).max())
                          for e, g in pairs for a, b in zip(e.motions, g.motions))
    out["joint_quat"] = max(float(np.abs(a.joint_quat - b.joint_quat).max())
                            for e, g in pairs for a, b in zip(e.motions, g.motions))
    out["joint_error"] = max(float(np.abs(e.joint_error - g.joint_error).max()) for e, g in pairs)
    out["failed_frames_equal"] = all(e.failed_frames == g.failed_frames for e, g in pairs)
    out["failures"] = int(sum(len(f) for f in pairs[-1][0].failed_frames))
    out["speedup"] = out["eager_s"] / out["graph_s"]
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0", help="Warp device (default cuda:0)")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 256], help="motions per projection (default 1 256)")
    p.add_argument("--seconds", type=float, nargs="+", default=[4.0, 9.8], help="motion lengths [s] (default 4 9.8)")
    p.add_argument("--fps", type=float, default=20.0, help="fps of the motions (default 20, HumanML3D's)")
    p.add_argument("--repeats", type=int, default=3, help="timed projections per measurement (default 3)")
    p.add_argument("--tolerance", type=float, default=1e-4, help="largest allowed absolute difference (default 1e-4)")
    p.add_argument("--observation-kernel", action="store_true",
                   help="both modes with the one-launch observation (ImitationEnvConfig.observation_kernel)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = p.parse_args()
    wp.init()
    if a.device.startswith("cuda") and not wp.is_cuda_available():
        print("projection_graph_check: no CUDA device (the graphed projection is CUDA only)", file=sys.stderr)
        return 2
    ok, rows = True, []
    for sec in a.seconds:
        frames = int(round(sec * a.fps))
        for b in a.batch:
            r = compare_projection(a.device, b, frames, a.fps, a.repeats, observation_kernel=a.observation_kernel)
            rows.append(r)
            good = r["failed_frames_equal"] and max(r["root_pos"], r["joint_quat"], r["joint_error"]) <= a.tolerance
            ok &= good
            print(f"{a.device} batch {b:4d}  {frames} frames at {a.fps:g} fps ({sec:g} s): eager {r['eager_s']:.3f} s, "
                  f"graph {r['graph_s']:.3f} s per projection (x{r['speedup']:.1f}; host setup {r['setup_s']:.3f} s of each); "
                  f"max |diff| root_pos "
                  f"{r['root_pos']:.3g}, joint_quat {r['joint_quat']:.3g}, joint_error {r['joint_error']:.3g}; "
                  f"failures {r['failures']}, failure frames equal: {r['failed_frames_equal']}"
                  f"{'' if good else '  MISMATCH'}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    print("OK" if ok else f"MISMATCH (tolerance {a.tolerance})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
