"""Simulator throughput: physics steps/s and env samples/s, ours (Warp) beside MuJoCo.

Scene: the default humanoid standing on the ground under stable PD toward its rest pose (the
identity targets), ``SimConfig()`` rates (30 Hz control, ``dt = 1 / (60 substeps)``).

* ours: ``Simulator.step`` on N envs (CPU: 1, 64, 1024; CUDA, when present: also 8192, 32768);
  one env sample is one 30 Hz control step with its ``2 substeps`` integration steps.
* MuJoCo: one thread, ``mj_step`` on the identical ``to_mjcf()`` model at the same ``dt`` (Euler
  integrator), PD with ``kd`` as MuJoCo's (implicit) joint damping and the ``kp`` torque computed
  in numpy before every physics step; reported with the numpy PD included and for ``mj_step``
  alone.

Usage: ``python benchmarks/sim_throughput.py [--quick] [--device cpu|cuda] [--envs 1 64 ...]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import warp as wp

from warp_physdiff.body.mjcf import to_mjcf
from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator


def measure_ours(num_envs: int, device: str, seconds: float, config: SimConfig | None = None) -> dict:
    """Run ``Simulator.step`` for about ``seconds`` of wall time; returns rates and the final
    number of non-finite envs."""
    config = config or SimConfig()
    sim = Simulator(Model.from_spec(default_body(), num_envs, device=device, config=config))
    a, b = sim.make_state(), sim.make_state()
    c = sim.make_control()
    for _ in range(2):  # compile, load and (CUDA) capture both graphs
        sim.step(a, b, c)
        sim.step(b, a, c)
    wp.synchronize_device(device)
    steps = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(5):
            sim.step(a, b, c)
            a, b = b, a
        steps += 5
        wp.synchronize_device(device)
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    samples = steps * num_envs / elapsed
    return {
        "sim": f"ours ({device})",
        "envs": num_envs,
        "samples_per_s": samples,
        "physics_steps_per_s": samples * config.steps_per_control,
        "nonfinite": int(a.nonfinite.numpy().sum()),
    }


def measure_mujoco(seconds: float, config: SimConfig | None = None) -> list[dict]:
    """MuJoCo, one thread, the same scene; rows with and without the numpy PD."""
    import mujoco

    config = config or SimConfig()
    spec = default_body()
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec, timestep=config.dt))
    d = mujoco.MjData(m)
    from warp_physdiff.body import skeleton

    order = skeleton.DFS_TO_SMPL[1:]
    kp = spec.kp[order][:, None]
    lim = spec.torque_limit[order][:, None]
    # kd as MuJoCo joint damping, which its Euler integrator treats implicitly (explicit kd on
    # the light hands is unstable at this dt); kp explicit
    m.dof_damping[6:] = np.repeat(spec.kd[order] + spec.damping[order], 3)
    steps = 0
    t_step = 0.0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(config.steps_per_control):
            quat = d.qpos[7:].reshape(23, 4)
            err = rot.quat_to_rotvec(rot.quat_conj(quat))  # target: identity
            d.qfrc_applied[6:] = np.clip(kp * err, -lim, lim).ravel()
            s = time.perf_counter()
            mujoco.mj_step(m, d)
            t_step += time.perf_counter() - s
            steps += 1
    elapsed = time.perf_counter() - t0
    ctrl = steps / config.steps_per_control
    return [
        {"sim": "mujoco (1 thread, numpy PD)", "envs": 1, "samples_per_s": ctrl / elapsed,
         "physics_steps_per_s": steps / elapsed, "nonfinite": int(not np.all(np.isfinite(d.qpos)))},
        {"sim": "mujoco mj_step only", "envs": 1, "samples_per_s": ctrl / t_step,
         "physics_steps_per_s": steps / t_step, "nonfinite": int(not np.all(np.isfinite(d.qpos)))},
    ]


def print_table(rows: list[dict]) -> None:
    print(f"{'simulator':32s} {'envs':>7s} {'env samples/s':>15s} {'physics steps/s':>17s} {'NaN envs':>9s}")
    for r in rows:
        print(f"{r['sim']:32s} {r['envs']:7d} {r['samples_per_s']:15.1f} {r['physics_steps_per_s']:17.1f} {r['nonfinite']:9d}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (0.5 s each)")
    parser.add_argument("--device", default=None, help="Warp device; default: cpu, plus cuda when present")
    parser.add_argument("--envs", type=int, nargs="*", default=None, help="env counts (default per device)")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement [s]")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    seconds = 0.5 if args.quick else args.seconds
    devices = [args.device] if args.device else (["cpu", "cuda:0"] if wp.is_cuda_available() else ["cpu"])
    cfg = SimConfig()
    print(f"SimConfig: substeps={cfg.substeps}, dt={cfg.dt:.6f} s, {cfg.steps_per_control} physics steps per 30 Hz control step")
    rows = measure_mujoco(seconds, cfg)
    for dev in devices:
        counts = args.envs or ([1, 64, 1024] if dev == "cpu" else [1, 64, 1024, 8192, 32768])
        if args.quick and dev == "cpu":
            counts = [n for n in counts if n <= 1024]
        for n in counts:
            rows.append(measure_ours(n, dev, seconds, cfg))
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
