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
restart), and whether the failure frames are equal. Next to them, the rounding envelope: the
same differences between the eager projection and the eager projection of the motions moved by
one or two float32 ulps (``--no-envelope`` skips it). The closed loop (policy, contact, resets)
amplifies any rounding difference over the frames, and torch's reductions may round differently
inside a graph capture, so at large batch graphed and eager differ by about as much as the
envelope with nothing wrong (one ulp of the input grows to ~2e-5 m within 20 frames on CPU).
Exit code 1 when a difference exceeds both ``--tolerance`` and 10x the envelope, or the failure
frames differ where the envelope's do not; 2 without CUDA. ``--device cpu`` runs the comparison
where the option is ignored (a dry run of this script).
"""

from __future__ import annotations

import argparse
import dataclasses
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


def perturbed(motions: list[Motion], seed: int = 0) -> list[Motion]:
    """The motions with every root coordinate moved by a relative 2^-22 (one or two float32
    ulps, random sign): the smallest change of the input the float32 simulation sees."""
    rng = np.random.default_rng(seed)
    out = []
    for m in motions:
        sign = rng.choice([-1.0, 1.0], size=m.root_pos.shape)
        out.append(dataclasses.replace(m, root_pos=m.root_pos * (1 + sign * 2.0 ** -22), meta=dict(m.meta)))
    return out


def _diffs(a, b) -> dict:
    """Largest differences of two projection results (lists of results: compared pairwise)."""
    return {"root_pos": max(float(np.abs(x.root_pos - y.root_pos).max()) for r, q in zip(a, b) for x, y in zip(r.motions, q.motions)),
            "joint_quat": max(float(np.abs(x.joint_quat - y.joint_quat).max()) for r, q in zip(a, b) for x, y in zip(r.motions, q.motions)),
            "joint_error": max(float(np.abs(r.joint_error - q.joint_error).max()) for r, q in zip(a, b)),
            "failed_frames_equal": all(r.failed_frames == q.failed_frames for r, q in zip(a, b))}


def compare_projection(device: str, batch: int, frames: int, fps: float = 20.0, repeats: int = 1,
                       hidden: tuple[int, ...] = (1024, 1024, 512), seed: int = 0,
                       observation_kernel: bool = False, envelope: bool = False) -> dict:
    """Eager vs graphed projection of ``batch`` motions of ``frames`` frames: times [s] and differences
    (``observation_kernel``: both with ``ImitationEnvConfig.observation_kernel``).

    ``envelope``: also the rounding envelope, the same differences between the eager projection
    and the eager projection of the motions changed by an ulp (:func:`perturbed`): the closed
    loop of policy, contact and resets amplifies any rounding difference, so graphed and eager
    drift apart at large batch without anything being wrong (``envelope_*`` keys)."""
    torch.manual_seed(seed)
    policy = ActorCritic(observation_dim(1), 75, hidden=hidden)
    motions = motions_of(batch, frames, fps)
    out: dict = {"device": device, "batch": batch, "frames": frames, "fps": fps, "repeats": repeats,
                 "observation_kernel": observation_kernel}
    env_config = ImitationEnvConfig(observation_kernel=observation_kernel)
    results = {}
    for graph in (False, True):
        proj = PhysicsProjector(policy, env_config=env_config, device=device, config=ProjectorConfig(cuda_graph=graph, observation_kernel=observation_kernel))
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
    d = _diffs([results[False][0], results[False][1]], [results[True][0], results[True][1]])
    out.update(d)
    out["failures"] = int(sum(len(f) for f in results[False][1].failed_frames))
    if envelope:
        proj = PhysicsProjector(policy, env_config=env_config, device=device, config=ProjectorConfig(cuda_graph=False, observation_kernel=observation_kernel))
        e = _diffs([results[False][1]], [proj.project_with_info(perturbed(motions, seed))])
        out.update({f"envelope_{k}": v for k, v in e.items()})
    out["speedup"] = out["eager_s"] / out["graph_s"]
    return out


ENVELOPE_FACTOR = 10.0
"""How far past the rounding envelope a graphed difference may go: both are one sample of a
chaotic divergence seeded by rounding, so their sizes agree in order of magnitude, not exactly."""


def within(r: dict, tolerance: float, factor: float = ENVELOPE_FACTOR) -> bool:
    """Whether graphed and eager agree: every difference at most ``tolerance`` or, with an
    envelope, ``factor`` times it; the failure frames equal (or, with an envelope, differing there too)."""
    keys = ("root_pos", "joint_quat", "joint_error")
    if "envelope_root_pos" not in r:
        return r["failed_frames_equal"] and all(r[k] <= tolerance for k in keys)
    frames_ok = r["failed_frames_equal"] or not r["envelope_failed_frames_equal"]
    return frames_ok and all(r[k] <= max(tolerance, factor * r[f"envelope_{k}"]) for k in keys)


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
    p.add_argument("--no-envelope", action="store_true",
                   help="skip the rounding envelope (one more eager projection per measurement)")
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
            r = compare_projection(a.device, b, frames, a.fps, a.repeats, observation_kernel=a.observation_kernel,
                                   envelope=not a.no_envelope)
            rows.append(r)
            good = within(r, a.tolerance, ENVELOPE_FACTOR)
            ok &= good
            print(f"{a.device} batch {b:4d}  {frames} frames at {a.fps:g} fps ({sec:g} s): eager {r['eager_s']:.3f} s, "
                  f"graph {r['graph_s']:.3f} s per projection (x{r['speedup']:.1f}; host setup {r['setup_s']:.3f} s of each); "
                  f"max |diff| root_pos "
                  f"{r['root_pos']:.3g}, joint_quat {r['joint_quat']:.3g}, joint_error {r['joint_error']:.3g}; "
                  f"failures {r['failures']}, failure frames equal: {r['failed_frames_equal']}"
                  + (f"; envelope root_pos {r['envelope_root_pos']:.3g}, joint_quat {r['envelope_joint_quat']:.3g}, "
                     f"joint_error {r['envelope_joint_error']:.3g}, failure frames equal: {r['envelope_failed_frames_equal']}"
                     if "envelope_root_pos" in r else "")
                  + ("" if good else "  MISMATCH"), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    print("OK" if ok else f"MISMATCH (tolerance {a.tolerance}, or {ENVELOPE_FACTOR:g}x the rounding envelope)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
