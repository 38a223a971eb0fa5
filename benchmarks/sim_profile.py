"""Where a physics step's time goes: time per kernel of ``Simulator._substep`` (one launch each).

Scene: the humanoid standing under PD (as ``sim_throughput.py``), ``SimConfig()``. Every stage
is launched ``--repeats`` times on the same arrays (the stages read their inputs only, so
repeats do the same work) and timed with the device synchronized around the batch; on CUDA the
repeats are captured as one CUDA graph, so the figure is device time without launch overhead.
Prints microseconds per launch and per env, and each stage's share of the step.

Usage: ``python benchmarks/sim_profile.py [--device cpu|cuda:0] [--envs 64 1024] [--repeats 50]``.
"""

from __future__ import annotations

import argparse
import time

import warp as wp

from warp_physdiff.body.spec import default_body
from warp_physdiff.kernels import contact as _contact
from warp_physdiff.kernels import dynamics as _dynamics
from warp_physdiff.kernels import integrate as _integrate
from warp_physdiff.kernels import kinematics as _kinematics
from warp_physdiff.kernels import pd as _pd
from warp_physdiff.sim import Model, SimConfig, Simulator


def stages(sim: Simulator, a, b, control) -> dict:
    """The substep's stages as callables (the fast path's launches, in order)."""
    m, sc, cfg, dt = sim.model, sim._scratch, sim.config, sim.config.dt
    return {
        "kinematics": lambda: sim._kinematics(a),
        "body_forces": lambda: _dynamics.body_forces(m, m.gravity, a.body_rot, control.root_wrench, sc.body_f_ext),
        "ground_contact": lambda: _contact.ground_contact(m, cfg, dt, a.body_pos, a.body_rot, a.body_vel, sc.body_f_ext,
                                                          sc.body_inertia_ext, sc.contact_depth),
        "stable_pd": lambda: _pd.stable_pd(m, dt, a.q, a.qd, control.joint_target, sc.tau, sc.joint_inertia),
        "aba": lambda: _dynamics.aba(m, sc, dt, a.q, a.qd, a.body_rot, a.body_vel, sc.tau, sc.joint_inertia,
                                     sc.body_f_ext, sc.body_inertia_ext, sc.qdd),
        "integrate": lambda: _integrate.integrate(m, dt, a.q, a.qd, sc.qdd, a.nonfinite, b.q, b.qd, b.nonfinite),
    }


def profile(num_envs: int, device: str, repeats: int) -> dict[str, float]:
    """Seconds per launch of each stage at ``num_envs`` envs."""
    sim = Simulator(Model.from_spec(default_body(), num_envs, device=device, config=SimConfig()))
    a, b = sim.make_state(), sim.make_state()
    control = sim.make_control()
    sim.step(a, b, control)  # compile and load every module
    out = {}
    cuda = wp.get_device(device).is_cuda
    for name, fn in stages(sim, a, b, control).items():
        fn()
        if cuda:
            with wp.ScopedCapture(device=device) as cap:
                for _ in range(repeats):
                    fn()
            run = lambda: wp.capture_launch(cap.graph)  # noqa: E731
        else:
            def run():
                for _ in range(repeats):
                    fn()
        run()
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        run()
        wp.synchronize_device(device)
        out[name] = (time.perf_counter() - t0) / repeats
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="Warp device")
    parser.add_argument("--envs", type=int, nargs="*", default=[64, 1024], help="env counts")
    parser.add_argument("--repeats", type=int, default=50, help="launches per stage")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    for n in args.envs:
        times = profile(n, args.device, args.repeats)
        total = sum(times.values())
        print(f"{args.device}, {n} envs: one physics step = {1e6 * total:.1f} us ({1e6 * total / n:.3f} us per env)")
        for name, t in times.items():
            print(f"  {name:15s} {1e6 * t:10.1f} us  {1e6 * t / n:8.3f} us/env  {100 * t / total:5.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
