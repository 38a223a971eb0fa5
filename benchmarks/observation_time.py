"""Time and operator count of one imitation observation: torch operators vs the one-launch Warp kernel.

Usage::

    python benchmarks/observation_time.py                                   # cpu, batch 1 and 1024
    python benchmarks/observation_time.py --device cuda:0 --batch 1 1024 8192 --frames 1 2

For each batch size B and number of future frames K, an :class:`ImitationEnv` of B envs on
synthetic strides (:func:`env_throughput.synthetic_motions`) is reset, and the observation of
its state against its next K reference frames is computed by
:func:`~warp_physdiff.imitation.observation.imitation_observation` (torch) and
:func:`~warp_physdiff.kernels.observation.imitation_observation_warp` (``ImitationEnvConfig.
observation_kernel``). Printed per variant: the aten operators dispatched by one call (views
make no kernel), the Warp launches, and the mean wall time of ``--repeats`` calls after one
warm-up (the device synchronised before reading the clock), plus the largest absolute
difference between the two. The reference lookup (``MotionLibrary.frames``, the same for both)
is done once outside the timed calls.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import torch
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_throughput, projection_time, also under python -P

from env_throughput import synthetic_motions  # noqa: E402
from projection_time import _VIEW_OPS, CountingOps, counting_warp_launches  # noqa: E402

from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig  # noqa: E402
from warp_physdiff.imitation.library import MotionLibrary  # noqa: E402
from warp_physdiff.imitation.observation import imitation_observation  # noqa: E402
from warp_physdiff.imitation.training import torch_device  # noqa: E402
from warp_physdiff.kernels.observation import imitation_observation_warp  # noqa: E402


def measure(device: str, batch: int, frames: int, repeats: int) -> None:
    """Print both variants' operator counts and times for ``batch`` envs and ``frames`` future frames."""
    lib = MotionLibrary(synthetic_motions(8, T=61), device=torch_device(device))
    env = ImitationEnv(lib, batch, ImitationEnvConfig(num_future_frames=frames), device=device)
    env.reset()
    t = env.state.torch()
    args = (t.body_pos, t.body_quat, t.body_lin_vel, t.body_ang_vel, env._future(env.clip, env.frame))
    cuda = env.device.type == "cuda"
    results = {}
    for name, fn in (("torch", imitation_observation), ("kernel", imitation_observation_warp)):
        results[name] = fn(*args)  # warm-up (module loading, lazy init)
        ops, launches = Counter(), Counter()
        with CountingOps(ops), counting_warp_launches(launches):
            fn(*args)
        views = sum(v for k, v in ops.items() if k in _VIEW_OPS)
        if cuda:
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn(*args)
        if cuda:
            torch.cuda.synchronize()
        dt = (time.perf_counter() - t0) / repeats
        print(f"{device:8s} batch {batch:5d} K {frames}  {name:6s}: {sum(ops.values()):4d} aten operators "
              f"({views} views), {sum(launches.values())} Warp launches, {1e3 * dt:8.3f} ms per observation", flush=True)
    diff = (results["torch"] - results["kernel"]).abs().max().item()
    print(f"{device:8s} batch {batch:5d} K {frames}  max |torch - kernel| {diff:.3g}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", nargs="*", default=None, help="Warp devices (default: cpu, and cuda:0 if present)")
    p.add_argument("--batch", type=int, nargs="*", default=[1, 1024], help="envs (default 1 1024)")
    p.add_argument("--frames", type=int, nargs="*", default=[1], help="future reference frames K (default 1)")
    p.add_argument("--repeats", type=int, default=50, help="timed calls (default 50)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    wp.init()
    devices = a.device or (["cpu"] + (["cuda:0"] if wp.is_cuda_available() else []))
    for dev in devices:
        for b in a.batch:
            for k in a.frames:
                measure(dev, b, k, a.repeats)


if __name__ == "__main__":
    main()
