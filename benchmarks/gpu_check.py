"""CPU vs CUDA: the same rollout on both devices, their difference, and CUDA throughput.

Rollout: 64 humanoids from random poses and velocities with random PD targets (fixed seed),
1 s (30 control steps) with contacts and gravity, and the same without contacts. Prints the
largest |q_cpu - q_cuda| after 1 control step and after 1 s, then
``benchmarks/sim_throughput.py``'s table on CUDA (1 ... 32768 envs).

Usage: ``python benchmarks/gpu_check.py [--quick]`` (needs a CUDA device).

Where Warp's CPU backend is missing on the GPU machine (a Warp install without its CPU compiler),
record the CPU rollouts elsewhere and compare against the file:
``python benchmarks/gpu_check.py --save-reference cpu_ref.npz`` (any machine), then
``python benchmarks/gpu_check.py --reference cpu_ref.npz`` (on the GPU machine).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

from warp_physdiff.body.spec import default_body
from warp_physdiff.sim import Model, SimConfig, Simulator


def random_batch(n: int, seed: int = 0):
    """(q (n, 99), qd (n, 75), joint targets (n, 23, 4)) near the rest pose, float64."""
    rng = np.random.default_rng(seed)
    model = Model.from_spec(default_body(), 1)
    q = np.tile(model.rest_q(), (n, 1))
    q[:, 2] += 0.05
    quats = np.tile([1.0, 0, 0, 0], (n, 23, 1)) + rng.normal(size=(n, 23, 4)) * 0.15
    q[:, 7:] = (quats / np.linalg.norm(quats, axis=-1, keepdims=True)).reshape(n, -1)
    qd = rng.normal(size=(n, 75)) * 0.3
    tgt = np.tile([1.0, 0, 0, 0], (n, 23, 1)) + rng.normal(size=(n, 23, 4)) * 0.15
    return q, qd, tgt / np.linalg.norm(tgt, axis=-1, keepdims=True)


def rollout(device: str, config: SimConfig, steps: int, n: int = 64) -> list[np.ndarray]:
    """``q`` after each control step (list of (n, 99) arrays) on ``device``."""
    q, qd, tgt = random_batch(n)
    sim = Simulator(Model.from_spec(default_body(), n, device=device, config=config))
    a, b = sim.make_state(), sim.make_state()
    c = sim.make_control()
    c.joint_target.assign(tgt.astype(np.float32))
    sim.reset(a, np.arange(n), q, qd)
    out = []
    for _ in range(steps):
        sim.step(a, b, c)
        a, b = b, a
        out.append(a.q.numpy().copy())
    return out


CASES = (("contacts on", SimConfig()), ("contacts off", SimConfig(contact=False)))
"""The compared scenes: (name, config)."""


def cpu_cuda_difference(config: SimConfig, steps: int = 30, device: str = "cuda:0",
                        cpu: list[np.ndarray] | None = None) -> tuple[float, float]:
    """Largest |q_cpu - q_cuda| after the first control step and after ``steps`` steps
    (``cpu``: the CPU rollout recorded earlier, else it is run here)."""
    cpu = rollout("cpu", config, steps) if cpu is None else cpu
    gpu = rollout(device, config, steps)
    return float(np.abs(cpu[0] - gpu[0]).max()), float(np.abs(cpu[-1] - gpu[-1]).max())


def save_reference(path: str, steps: int = 30) -> None:
    """Record the CPU rollouts of :data:`CASES` in ``path`` (.npz: ``q_<i>`` (steps, 64, 99))."""
    np.savez_compressed(path, **{f"q_{i}": np.stack(rollout("cpu", cfg, steps)) for i, (_, cfg) in enumerate(CASES)})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short throughput runs")
    parser.add_argument("--save-reference", metavar="NPZ", help="record the CPU rollouts in NPZ and stop")
    parser.add_argument("--reference", metavar="NPZ", help="compare CUDA against CPU rollouts recorded in NPZ "
                                                            "(no CPU simulation here)")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    if args.save_reference:
        save_reference(args.save_reference)
        print(f"wrote {args.save_reference}")
        return 0
    if not wp.is_cuda_available():
        print("no CUDA device: nothing to compare")
        return 1
    print(f"device: {wp.get_device('cuda:0').name}")
    ref = np.load(args.reference) if args.reference else None
    for i, (name, cfg) in enumerate(CASES):
        cpu = list(ref[f"q_{i}"]) if ref is not None else None
        first, last = cpu_cuda_difference(cfg, cpu=cpu)
        print(f"CPU vs CUDA, 64 envs, {name}: max|dq| after 1 control step {first:.3g}, after 1 s {last:.3g}")
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling script, also under python -P
    from sim_throughput import measure_ours, print_table

    seconds = 0.5 if args.quick else 3.0
    rows = [measure_ours(n, "cuda:0", seconds) for n in (1, 64, 1024, 8192, 32768)]
    if ref is None:
        rows += [measure_ours(n, "cpu", seconds) for n in (1, 1024)]
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
