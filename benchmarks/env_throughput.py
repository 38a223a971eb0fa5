"""ImitationEnv throughput: env samples (policy steps x envs) per second, CPU and CUDA.

Usage::

    python benchmarks/env_throughput.py                          # CPU, and CUDA if present
    python benchmarks/env_throughput.py --device cuda:0 --num-envs 1024 8192 --corpus DIR
    python benchmarks/env_throughput.py --with-policy            # include the policy's forward pass
    python benchmarks/env_throughput.py --device cuda:0 --graph-step  # eager vs one-graph step
    python benchmarks/env_throughput.py --observation-kernel     # the observation in one Warp launch
    python benchmarks/env_throughput.py --hard-start-share 0.2   # uniform vs failure-weighted starts

Without ``--corpus`` the references are synthetic strides (the same shapes as a corpus). Each
measurement runs ``--warmup`` steps (Warp compilation, CUDA graph capture), then times
``--steps`` env steps with random actions (std 0.173, as in training), synchronising the device
before reading the clock. With ``--graph-step``, every CUDA measurement is made twice, with the
eager step and with the whole step replayed as one CUDA graph (``ImitationEnvConfig.
cuda_graph_step``; its first call and the captures of its two graphs fall in the warm-up, which
is then at least 3 steps); on CPU the option does nothing and is not repeated. With
``--observation-kernel`` every measurement uses ``ImitationEnvConfig.observation_kernel``. With
``--hard-start-share X`` every measurement is made at share 0 and at X
(``ImitationEnvConfig.hard_start_share``: the segment counts updated each step, the hard draws
at each reset).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import warp as wp

from warp_physdiff.imitation.env import ACT_DIM, ImitationEnv, ImitationEnvConfig
from warp_physdiff.imitation.library import MotionLibrary
from warp_physdiff.imitation.training import torch_device
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.policy import ActorCritic


def synthetic_motions(n: int = 8, T: int = 120) -> list[Motion]:
    out = []
    for k in range(n):
        t = np.arange(T) / 30.0
        q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
        y = np.array([0.0, 1.0, 0.0])
        swing = 0.3 * np.sin(2 * np.pi * (1 + 0.1 * k) * t)
        q[:, 1] = rot.quat_from_axis_angle(y, -swing)
        q[:, 2] = rot.quat_from_axis_angle(y, swing)
        q[:, 4] = rot.quat_from_axis_angle(y, 0.3 + 0.3 * np.sin(2 * np.pi * t + 1.0))
        q[:, 5] = rot.quat_from_axis_angle(y, 0.3 - 0.3 * np.sin(2 * np.pi * t + 1.0))
        root = np.stack([t, np.zeros(T), np.full(T, 0.93)], -1)
        out.append(Motion(30.0, root, q, name=f"synthetic_{k}"))
    return out


def measure(device: str, num_envs: int, steps: int, warmup: int, corpus: str | None, with_policy: bool,
            graph_step: bool = False, observation_kernel: bool = False, hard_start_share: float = 0.0) -> dict:
    tdev = torch_device(device)
    if corpus:
        lib = MotionLibrary.from_corpus(corpus, "train", device=tdev)
    else:
        lib = MotionLibrary(synthetic_motions(), device=tdev)
    env = ImitationEnv(lib, num_envs=num_envs, device=device, config=ImitationEnvConfig(cuda_graph_step=graph_step, observation_kernel=observation_kernel,
                                                                                 hard_start_share=hard_start_share))
    if graph_step:
        warmup = max(warmup, 3)  # eager first call, then one capture per simulator buffer order
    policy = ActorCritic(env.obs_dim, env.act_dim).to(tdev) if with_policy else None
    gen = torch.Generator(device=tdev).manual_seed(0)
    obs = env.reset()

    def one():
        nonlocal obs
        noise = 0.173 * torch.randn(num_envs, ACT_DIM, generator=gen, device=tdev)
        action = noise + (policy.act(obs) if policy is not None else 0.0)
        obs, *_ = env.step(action)

    for _ in range(warmup):
        one()
    wp.synchronize_device(device)
    if tdev.type == "cuda":
        torch.cuda.synchronize(tdev)
    t0 = time.perf_counter()
    for _ in range(steps):
        one()
    wp.synchronize_device(device)
    if tdev.type == "cuda":
        torch.cuda.synchronize(tdev)
    dt = time.perf_counter() - t0
    return {"device": device, "num_envs": num_envs, "steps": steps, "seconds": dt,
            "samples_per_s": num_envs * steps / dt, "ms_per_step": 1e3 * dt / steps,
            "substeps": env.model.config.substeps, "policy": with_policy, "torch_threads": torch.get_num_threads(),
            "references": "corpus" if corpus else "synthetic", "graph_step": graph_step and tdev.type == "cuda",
            "observation_kernel": observation_kernel, "hard_start_share": hard_start_share}


def row(r: dict) -> str:
    """One line of the results table."""
    return (f"{r['device']:8s} envs {r['num_envs']:6d}  {r['samples_per_s']:12.0f} samples/s  {r['ms_per_step']:8.2f} ms/step"
            f"  (substeps {r['substeps']}, torch threads {r['torch_threads']}, {r['references']} references, "
            f"policy {'on' if r['policy'] else 'off'}, graph step {'on' if r['graph_step'] else 'off'}, "
            f"observation kernel {'on' if r.get('observation_kernel') else 'off'}, "
            f"hard-start share {r.get('hard_start_share', 0.0):g})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", nargs="*", default=None, help="Warp devices (default: cpu, and cuda:0 if present)")
    p.add_argument("--num-envs", type=int, nargs="*", default=None,
                   help="env counts (default: 64 on CPU; 1024 and 8192 on CUDA)")
    p.add_argument("--steps", type=int, default=None, help="timed steps (default 20 on CPU, 200 on CUDA)")
    p.add_argument("--warmup", type=int, default=5, help="untimed steps first")
    p.add_argument("--corpus", default=None, help="corpus folder (train split) instead of synthetic references")
    p.add_argument("--with-policy", action="store_true", help="include the (1024, 1024, 512) policy's forward pass")
    p.add_argument("--graph-step", action="store_true",
                   help="on CUDA, time the one-CUDA-graph step (ImitationEnvConfig.cuda_graph_step) beside the eager one")
    p.add_argument("--observation-kernel", action="store_true",
                   help="the observation in one Warp launch (ImitationEnvConfig.observation_kernel)")
    p.add_argument("--hard-start-share", type=float, default=0.0, metavar="X",
                   help="also measure with this share of failure-weighted episode starts (each measurement at 0 and X)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = p.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    wp.init()
    devices = a.device or (["cpu"] + (["cuda:0"] if wp.is_cuda_available() else []))
    results = []
    for dev in devices:
        cuda = dev.startswith("cuda")
        for n in a.num_envs or ([1024, 8192] if cuda else [64]):
            for graph in ([False, True] if a.graph_step and cuda else [False]):
                for share in ([0.0, a.hard_start_share] if a.hard_start_share > 0 else [0.0]):
                    r = measure(dev, n, a.steps or (200 if cuda else 20), a.warmup, a.corpus, a.with_policy, graph,
                                a.observation_kernel, share)
                    results.append(r)
                    print(row(r), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
