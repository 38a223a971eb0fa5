"""Time of one physics projection: ``PhysicsProjector.project`` on a batch of motions.

Usage::

    python benchmarks/projection_time.py                         # CPU (and CUDA if present)
    python benchmarks/projection_time.py --device cuda:0 --batch 1 32 256 --frames 196 --fps 20
    python benchmarks/projection_time.py --device cuda:0 --no-cuda-graph   # the eager control step
    python benchmarks/projection_time.py --device cpu --batch 1 --profile  # where a control step's time goes
    python benchmarks/projection_time.py --device cpu --batch 1 --profile --observation-kernel  # the one-launch observation

The policy is the paper-size network with random weights (timing does not depend on training);
motions are synthetic strides of ``--frames`` frames at ``--fps`` (resampled to 30 fps inside).
The first call per batch size is a warm-up (compilation; on CUDA the graph captures) and is not
timed; the timed call restarts the projector's kept loop (same lengths: no new capture).

``--profile`` (per device and batch) instead runs ``--profile-steps`` control steps of the
projection's tracking loop (:class:`~warp_physdiff.imitation.tracking.TrackingLoop`) after one
warm-up step (graphed: three, the eager first step and the two captures) and prints, per
control step: the wall time, the host syncs and host-to-device copies (tensor reads on the host:
``item``, ``cpu``, ``numpy``, ``tolist``, ``bool()``, ``int()``, ``float()``, index use,
``nonzero``, boolean-mask indexing; ``torch.tensor`` and ``torch.as_tensor`` of host data), the
torch operator calls and the Warp kernel launches (each measured over its own run of
``--profile-steps`` steps, after the timed one), and the Python functions with the most own
time (cProfile, a third run).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import torch
import warp as wp
from torch.utils._python_dispatch import TorchDispatchMode

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_throughput, also under python -P

from env_throughput import synthetic_motions  # noqa: E402

from warp_physdiff.imitation.env import ImitationEnvConfig  # noqa: E402
from warp_physdiff.imitation.observation import observation_dim  # noqa: E402
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig  # noqa: E402
from warp_physdiff.imitation.tracking import SIM_FPS, TrackingLoop  # noqa: E402
from warp_physdiff.motion.ops import resample as resample_motion  # noqa: E402
from warp_physdiff.policy import ActorCritic  # noqa: E402

_SYNCS = ("item", "cpu", "numpy", "tolist", "__bool__", "__int__", "__float__", "__index__", "nonzero")


@contextmanager
def counting_host_syncs(counts: Counter):
    """Count (by kind) the tensor-to-host reads and host-to-device tensor creations made inside."""
    saved = {n: getattr(torch.Tensor, n) for n in _SYNCS}
    get, set_, tensor, as_tensor = torch.Tensor.__getitem__, torch.Tensor.__setitem__, torch.tensor, torch.as_tensor

    def counted(name, f):
        def g(*args, **kwargs):
            counts[name] += 1
            return f(*args, **kwargs)
        return g

    def masked(idx) -> bool:
        items = idx if isinstance(idx, tuple) else (idx,)
        return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items)

    def getitem(self, idx):
        if masked(idx):
            counts["boolean-mask indexing"] += 1
        return get(self, idx)

    def setitem(self, idx, value):
        if masked(idx):
            counts["boolean-mask assignment"] += 1
        return set_(self, idx, value)

    def from_host(data, *args, **kwargs):
        if not isinstance(data, torch.Tensor):
            counts["torch.as_tensor of host data"] += 1
        return as_tensor(data, *args, **kwargs)

    try:
        for n, f in saved.items():
            setattr(torch.Tensor, n, counted(f"Tensor.{n}", f))
        torch.Tensor.__getitem__, torch.Tensor.__setitem__ = getitem, setitem
        torch.tensor, torch.as_tensor = counted("torch.tensor", tensor), from_host
        yield counts
    finally:
        for n, f in saved.items():
            setattr(torch.Tensor, n, f)
        torch.Tensor.__getitem__, torch.Tensor.__setitem__ = get, set_
        torch.tensor, torch.as_tensor = tensor, as_tensor


_VIEW_OPS = frozenset({"view", "_unsafe_view", "reshape", "expand", "select", "slice", "unsqueeze", "squeeze", "t",
                       "transpose", "alias", "unbind", "split", "as_strided", "permute", "detach", "lift_fresh"})
"""Operators that make views (no kernel launch)."""


class CountingOps(TorchDispatchMode):
    """Count the aten operators dispatched inside (by name, overloads merged); a replayed CUDA
    graph dispatches none."""

    def __init__(self, counts: Counter) -> None:
        super().__init__()
        self.counts = counts

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.counts[func.__name__.split(".")[0]] += 1
        return func(*args, **(kwargs or {}))


@contextmanager
def counting_warp_launches(counts: Counter):
    """Count ``wp.launch`` calls (by kernel) made inside."""
    launch = wp.launch

    def counted(kernel, *args, **kwargs):
        counts[getattr(kernel, "key", str(kernel))] += 1
        return launch(kernel, *args, **kwargs)

    wp.launch = counted
    try:
        yield counts
    finally:
        wp.launch = launch


def profile_loop(proj: PhysicsProjector, motions, steps: int) -> None:
    """Print where the projection's control steps spend their time (see the module docstring)."""
    sim_in = [resample_motion(m, SIM_FPS) for m in motions]
    loop = TrackingLoop(sim_in, proj.policy, proj.env_config, proj.body, proj.device,
                        deterministic=proj.config.deterministic, residual=proj.config.residual,
                        cuda_graph=proj.config.cuda_graph)
    warm = 3 if loop.graphs is not None else 1  # graphed: the eager first step and the two captures
    steps = min(steps, (loop.num_frames - 1 - warm) // 3)
    cuda = loop.env.device.type == "cuda"

    def sync() -> None:
        if cuda:
            torch.cuda.synchronize()

    for _ in range(warm):  # module loading (graphed: the eager first step, the two captures)
        loop.step()
    sync()
    t0 = time.perf_counter()
    for _ in range(steps):
        loop.step()
    sync()
    dt = time.perf_counter() - t0
    syncs, launches, ops = Counter(), Counter(), Counter()
    with CountingOps(ops), counting_host_syncs(syncs), counting_warp_launches(launches):
        for _ in range(steps):
            loop.step()
    sync()
    views = sum(v for k, v in ops.items() if k in _VIEW_OPS)
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(steps):
        loop.step()
    sync()
    pr.disable()
    print(f"  {steps} control steps: {1e3 * dt / steps:.2f} ms per step")
    print(f"  host syncs / host-to-device copies per step: {sum(syncs.values()) / steps:g} {dict(syncs) or ''}")
    print(f"  torch operator calls per step (aten, at the dispatch level): {sum(ops.values()) / steps:g}, of which "
          f"views (no kernel) {views / steps:g}; Warp launches per step (on CUDA the simulator's substeps are "
          f"one graph): {sum(launches.values()) / steps:g}")
    print(f"  most frequent operators per step: "
          f"{', '.join(f'{k} {v / steps:g}' for k, v in ops.most_common(8))}")
    s = io.StringIO()
    pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
    lines = [ln for ln in s.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    print("  Python functions by own time (cProfile):")
    for ln in lines[start:start + 13]:
        print("   ", ln)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", nargs="*", default=None, help="Warp devices (default: cpu, and cuda:0 if present)")
    p.add_argument("--batch", type=int, nargs="*", default=[1, 32], help="motions per call (default 1 32)")
    p.add_argument("--frames", type=int, default=120, help="frames per motion (default 120)")
    p.add_argument("--fps", type=float, default=20.0, help="fps of the motions (default 20, HumanML3D's)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--no-cuda-graph", action="store_true", help="eager control steps on CUDA (ProjectorConfig.cuda_graph=False)")
    p.add_argument("--observation-kernel", action="store_true",
                   help="the observation in one Warp launch (ImitationEnvConfig.observation_kernel)")
    p.add_argument("--profile", action="store_true", help="profile the control steps instead of timing projections")
    p.add_argument("--profile-steps", type=int, default=30, help="control steps profiled (default 30)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    wp.init()
    devices = a.device or (["cpu"] + (["cuda:0"] if wp.is_cuda_available() else []))
    torch.manual_seed(0)
    policy = ActorCritic(observation_dim(1), 75)
    base = [resample_motion(m, a.fps) for m in synthetic_motions(8, T=int(a.frames * 30 / a.fps) + 1)]
    config = ProjectorConfig(cuda_graph=not a.no_cuda_graph, observation_kernel=a.observation_kernel)
    for dev in devices:
        env_config = ImitationEnvConfig(observation_kernel=a.observation_kernel)
        proj = PhysicsProjector(policy, env_config=env_config, device=dev, config=config)
        for b in a.batch:
            motions = [resample_motion(base[i % len(base)], a.fps, a.frames) for i in range(b)]
            if a.profile:
                print(f"{dev:8s} batch {b:5d}  {a.frames} frames at {a.fps:g} fps, cuda_graph={config.cuda_graph}, "
                      f"observation_kernel={a.observation_kernel}:")
                profile_loop(proj, motions, a.profile_steps)
                continue
            proj.project(motions)  # warm-up
            if dev.startswith("cuda"):
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            proj.project(motions)
            if dev.startswith("cuda"):
                torch.cuda.synchronize()
            dt = time.perf_counter() - t0
            print(f"{dev:8s} batch {b:5d}  {a.frames} frames at {a.fps:g} fps  {dt:8.3f} s per projection "
                  f"(cuda_graph={config.cuda_graph}, observation_kernel={a.observation_kernel})", flush=True)


if __name__ == "__main__":
    main()
