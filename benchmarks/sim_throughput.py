"""Simulator throughput: physics steps/s and env samples/s, ours (Warp) beside MuJoCo.

Scene: the default humanoid standing on the ground under stable PD toward its rest pose (the
identity targets), ``SimConfig()`` rates (30 Hz control, ``dt = 1 / (60 substeps)``).

* ours: ``Simulator.step`` on N envs (CPU: 1, 64, 1024, 8192; ``--quick`` up to 1024; CUDA:
  1 ... 32768), CUDA-graph captured on the GPU; one env sample is one 30 Hz control step with
  its ``2 substeps`` integration steps (dt = 1/120 s by default). On CUDA both kernel layouts
  are measured (``SimConfig.kernel_layout``: "fused", one thread per env; "levels", one
  launch per tree depth level).
* MuJoCo on the identical ``to_mjcf()`` model (Euler), the PD toward the rest pose as passive
  ball-joint stiffness ``kp`` and damping ``kd``, each engine at the largest of 1/60, 1/120,
  1/240, 1/480 s that keeps the scene standing for 2 s (found at start and printed): one thread
  (``mj_step``), ``mujoco.rollout`` with one thread per core, and MuJoCo Warp (``mujoco_warp``,
  CUDA, one control step captured as a CUDA graph). An engine that is not importable is listed
  as skipped.
* Columns: env samples/s, physics steps/s (summed over envs), simulated seconds per wall second
  (summed over envs), envs that went non-finite.

Usage: ``python benchmarks/sim_throughput.py [--quick] [--cuda-only] [--device cpu|cuda:0] [--envs 1 64 ...]
[--engines ours mujoco mujoco_warp]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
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
    layout = "" if sim.kernel_layout == "fused" else f", {sim.kernel_layout}"
    return _row(f"ours ({device}{layout})", num_envs, config.dt, samples * config.steps_per_control, int(a.nonfinite.numpy().sum()))


def mujoco_model(dt: float):
    """The identical ``to_mjcf()`` humanoid for MuJoCo at timestep ``dt`` [s] (Euler), with the
    PD toward the rest pose as MuJoCo passive terms: ``kp`` as ball-joint stiffness (spring to
    the identity rotation, explicit) and ``kd + damping`` as joint damping (implicit in Euler).
    The same model runs on MuJoCo, ``mujoco.rollout`` and MuJoCo Warp."""
    import mujoco

    from warp_physdiff.body import skeleton

    spec = default_body()
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec, timestep=dt))
    order = skeleton.DFS_TO_SMPL[1:]
    m.jnt_stiffness[1:] = spec.kp[order]
    m.dof_damping[6:] = np.repeat(spec.kd[order] + spec.damping[order], 3)
    return m


def _standing_ok(qpos0: np.ndarray, qpos: np.ndarray) -> bool:
    """Still standing: finite, pelvis within 5 cm of its start height, upright within 0.2 rad."""
    if not np.all(np.isfinite(qpos)):
        return False
    tilt = rot.quat_angle(rot.quat_mul(rot.quat_conj(qpos0[3:7]), qpos[3:7]))
    return abs(qpos[2] - qpos0[2]) < 0.05 and tilt < 0.2


def mujoco_stable_dt(seconds: float = 2.0) -> float:
    """The largest of 1/60, 1/120, 1/240, 1/480 s at which MuJoCo keeps the scene standing for
    ``seconds`` (and so does every smaller one of them)."""
    import mujoco

    ok = None
    for dt in (1 / 480, 1 / 240, 1 / 120, 1 / 60):
        m = mujoco_model(dt)
        d = mujoco.MjData(m)
        q0 = d.qpos.copy()
        for _ in range(int(round(seconds / dt))):
            mujoco.mj_step(m, d)
        if not _standing_ok(q0, d.qpos):
            break
        ok = dt
    if ok is None:
        raise RuntimeError("MuJoCo: the standing scene is unstable even at 1/480 s")
    return ok


def ours_stable(config: SimConfig, seconds: float = 2.0) -> bool:
    """Whether our simulator keeps the scene standing for ``seconds`` at ``config``'s rate."""
    sim = Simulator(Model.from_spec(default_body(), 1, device="cpu", config=config))
    a, b = sim.make_state(), sim.make_state()
    c = sim.make_control()
    q0 = a.q.numpy()[0].astype(np.float64)
    for _ in range(int(round(seconds * 30))):
        sim.step(a, b, c)
        a, b = b, a
    return _standing_ok(q0, a.q.numpy()[0].astype(np.float64))


def _row(sim: str, envs: int, dt: float, physics_steps_per_s: float, nonfinite: int, note: str = "") -> dict:
    """A table row from the total physics steps per second over all envs."""
    per_control = (1.0 / 30.0) / dt
    return {"sim": sim, "envs": envs, "dt": dt, "samples_per_s": physics_steps_per_s / per_control,
            "physics_steps_per_s": physics_steps_per_s, "sim_s_per_s": physics_steps_per_s * dt,
            "nonfinite": nonfinite, "note": note}


def measure_mujoco(seconds: float, dt: float) -> list[dict]:
    """MuJoCo, one thread, ``mj_step`` on one env of :func:`mujoco_model`."""
    import mujoco

    m = mujoco_model(dt)
    d = mujoco.MjData(m)
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(m, d)
        steps += 100
    elapsed = time.perf_counter() - t0
    return [_row("mujoco (1 thread)", 1, dt, steps / elapsed, int(not np.all(np.isfinite(d.qpos))))]


def measure_mujoco_rollout(num_envs: int, seconds: float, dt: float, threads: int) -> dict:
    """``mujoco.rollout`` of ``num_envs`` envs for one control step at a time on ``threads``
    threads (one ``MjData`` each), repeated for about ``seconds``."""
    import mujoco
    from mujoco import rollout

    m = mujoco_model(dt)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((num_envs, mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, datas[0], state[0], spec)
    state[:] = state[0]
    nstep = int(round((1.0 / 30.0) / dt))
    runs = 0
    with rollout.Rollout(nthread=threads) as r:
        t0 = time.perf_counter()
        while True:
            out, _ = r.rollout([m] * num_envs, datas, state, nstep=nstep)
            state = out[:, -1]
            runs += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds:
                break
    bad = int((~np.all(np.isfinite(state), axis=1)).sum())
    return _row(f"mujoco.rollout ({threads} threads)", num_envs, dt, runs * nstep * num_envs / elapsed, bad)


def measure_mujoco_warp(num_envs: int, seconds: float, dt: float, device: str = "cuda:0") -> dict:
    """MuJoCo Warp (``mujoco_warp``): ``mjw.step`` of one control step, captured as a CUDA graph
    on CUDA (plain launches on CPU, to check this code path without a GPU)."""
    import mujoco_warp as mjw

    mjm = mujoco_model(dt)
    with wp.ScopedDevice(device):
        return _measure_mujoco_warp(mjw, mjm, num_envs, seconds, dt, device)


def _measure_mujoco_warp(mjw, mjm, num_envs: int, seconds: float, dt: float, device: str) -> dict:
    m = mjw.put_model(mjm)
    # per world: up to 64 contacts (the four foot boxes on the plane need 16 to 32) and 256
    # constraint rows (4 per pyramidal contact), above MuJoCo Warp's defaults (48, 64)
    d = mjw.make_data(mjm, nworld=num_envs, nconmax=64, njmax=256)
    nstep = int(round((1.0 / 30.0) / dt))
    mjw.step(m, d)  # compile
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture() as capture:
            for _ in range(nstep):
                mjw.step(m, d)
        control_step = lambda: wp.capture_launch(capture.graph)  # noqa: E731
    else:
        def control_step():
            for _ in range(nstep):
                mjw.step(m, d)
    control_step()
    wp.synchronize()
    runs = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(5):
            control_step()
        runs += 5
        wp.synchronize()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    bad = int((~np.all(np.isfinite(d.qpos.numpy()), axis=1)).sum())
    name = "cuda" if wp.get_device(device).is_cuda else device
    return _row(f"mujoco_warp ({name})", num_envs, dt, runs * nstep * num_envs / elapsed, bad)


def _skipped(sim: str, why: str) -> dict:
    return {"sim": sim, "envs": 0, "dt": float("nan"), "samples_per_s": float("nan"), "physics_steps_per_s": float("nan"),
            "sim_s_per_s": float("nan"), "nonfinite": 0, "note": f"skipped: {why}"}


def print_table(rows: list[dict]) -> None:
    print(f"{'simulator':32s} {'envs':>6s} {'dt [ms]':>8s} {'env samples/s':>14s} {'physics steps/s':>16s} "
          f"{'sim s / wall s':>15s} {'NaN envs':>9s}")
    for r in rows:
        if r["note"].startswith("skipped"):
            print(f"{r['sim']:32s} {r['note']}")
            continue
        print(f"{r['sim']:32s} {r['envs']:6d} {1000 * r['dt']:8.3f} {r['samples_per_s']:14.1f} "
              f"{r['physics_steps_per_s']:16.1f} {r['sim_s_per_s']:15.1f} {r['nonfinite']:9d} {r['note']}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (0.5 s each), CPU sizes up to 1024 envs")
    parser.add_argument("--device", default=None, help="Warp device for ours; default: cpu, plus cuda when present")
    parser.add_argument("--cuda-only", action="store_true", help="only the GPU engines (ours on cuda:0, MuJoCo Warp)")
    parser.add_argument("--envs", type=int, nargs="*", default=None, help="env counts (default per device)")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement [s]")
    parser.add_argument("--threads", type=int, default=None, help="mujoco.rollout threads (default: all cores)")
    parser.add_argument("--engines", nargs="*", default=["ours", "mujoco", "mujoco_warp"],
                        choices=["ours", "mujoco", "mujoco_warp"], help="engines to measure (default: all)")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    seconds = 0.5 if args.quick else args.seconds
    cuda = wp.is_cuda_available()
    if args.cuda_only:
        if not cuda:
            print("--cuda-only: no CUDA device")
            return 1
        devices = ["cuda:0"]
    else:
        devices = [args.device] if args.device else (["cpu", "cuda:0"] if cuda else ["cpu"])
    cfg = SimConfig()
    rows: list[dict] = []
    mj_dt = None
    try:
        import mujoco  # noqa: F401

        mj_dt = mujoco_stable_dt()
    except ImportError:
        rows.append(_skipped("mujoco", "not importable"))
    ok = ours_stable(cfg)
    print(f"ours: SimConfig substeps={cfg.substeps}, dt={1000 * cfg.dt:.3f} ms ({cfg.steps_per_control} physics steps "
          f"per 30 Hz control step), standing 2 s: {'stable' if ok else 'UNSTABLE'}")
    if mj_dt is not None:
        print(f"MuJoCo (Euler, same MJCF, PD as passive stiffness/damping): largest stable dt of "
              f"1/60, 1/120, 1/240, 1/480 s: {1000 * mj_dt:.3f} ms; MuJoCo Warp runs the same model at it")
    cpu_counts = [1, 64, 1024] if args.quick else [1, 64, 1024, 8192]
    gpu_counts = [1, 64, 1024, 8192, 32768]
    if mj_dt is not None and not args.cuda_only and "mujoco" in args.engines:
        rows += measure_mujoco(seconds, mj_dt)
        threads = args.threads or (os.cpu_count() or 1)
        for n in (args.envs or cpu_counts):
            rows.append(measure_mujoco_rollout(n, seconds, mj_dt, threads))
    for dev in devices if "ours" in args.engines else []:
        counts = args.envs or (cpu_counts if dev == "cpu" else gpu_counts)
        for n in counts:
            rows.append(measure_ours(n, dev, seconds, dataclasses.replace(cfg, kernel_layout="fused")))
        if dev != "cpu":  # the per-level kernels (the CUDA default): more threads per env, more launches
            for n in counts:
                rows.append(measure_ours(n, dev, seconds, dataclasses.replace(cfg, kernel_layout="levels")))
    if "mujoco_warp" not in args.engines:
        pass
    elif cuda and mj_dt is not None:
        try:
            import mujoco_warp  # noqa: F401
        except ImportError as exc:
            rows.append(_skipped("mujoco_warp (cuda)", f"not importable ({exc})"))
        else:
            for n in (args.envs or gpu_counts):
                try:
                    rows.append(measure_mujoco_warp(n, seconds, mj_dt))
                except Exception as exc:  # a failed size is reported, not fatal
                    rows.append(_skipped(f"mujoco_warp (cuda) {n} envs", f"failed: {type(exc).__name__}: {exc}"))
    elif not cuda:
        rows.append(_skipped("mujoco_warp (cuda)", "no CUDA device"))
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
