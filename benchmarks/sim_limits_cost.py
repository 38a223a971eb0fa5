"""Cost of the joint limits (``SimConfig.joint_limits``) on the CPU or a CUDA device.

Scene: the humanoid standing at rest, identity PD targets. Prints the ``stable_pd`` launch (which
holds the limits) and a whole 30 Hz control step per env, limits off and on.

    python benchmarks/sim_limits_cost.py [--device cuda:0] [--envs 64 1024]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import warp as wp

from warp_physdiff.body.spec import default_body
from warp_physdiff.kernels import pd
from warp_physdiff.sim import Model, SimConfig, Simulator


def measure(num_envs: int, joint_limits: bool, device: str, launches: int = 50, steps: int = 20) -> tuple[float, float]:
    """(stable_pd launch, control step) [us per env]; the launch is the best of 5 runs."""
    sim = Simulator(Model.from_spec(default_body(), num_envs, device, SimConfig(joint_limits=joint_limits)))
    a, b, c = sim.make_state(), sim.make_state(), sim.make_control()
    sim.reset(a, np.arange(num_envs), np.tile(sim.model.rest_q(), (num_envs, 1)))
    sc = sim._scratch
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(launches):
            pd.stable_pd(sim.model, sim.config.dt, a.q, a.qd, c.joint_target, sc.tau, sc.joint_inertia)
        wp.synchronize_device(device)
        best = min(best, (time.perf_counter() - t) / launches / num_envs * 1e6)
    sim.step(a, b, c)  # loads / captures
    wp.synchronize_device(device)
    t = time.perf_counter()
    for _ in range(steps):
        sim.step(a, b, c)
        a, b = b, a
    wp.synchronize_device(device)
    return best, (time.perf_counter() - t) / steps / num_envs * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="Warp device")
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 1024], help="numbers of envs")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    print("| envs | joint_limits | stable_pd [us/env] | control step [us/env] |\n|---:|---|---:|---:|")
    for n in args.envs:
        for on in (False, True):
            launch, step = measure(n, on, args.device)
            print(f"| {n} | {on} | {launch:.3f} | {step:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
