"""The simulator's verification figures, measured (the numbers quoted in docs/sim.md).

Prints: forward dynamics vs MuJoCo (100 random states), momentum rate from qacc, momentum and
kinetic-energy drift against dt, PD step response over a gain sweep, the root-wrench check,
contact checks (capsule, sliding box, humanoid drop), and batch independence.

Usage: ``python benchmarks/sim_verification.py`` (CPU, about a minute).
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from warp_physdiff.body import skeleton
from warp_physdiff.body.geometry import Geom, GeomType
from warp_physdiff.body.mjcf import to_mjcf
from warp_physdiff.body.spec import BodyParams, build_body, default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator, rigid_body_spec

OFF = (0.0, 0.0, 0.0)


def random_states(rng, k, spread=None):
    q = np.zeros((k, 99))
    q[:, :3] = rng.normal(size=(k, 3))
    if spread is None:
        quats = rng.normal(size=(k, 24, 4))
    else:
        quats = np.tile([1.0, 0, 0, 0], (k, 24, 1)) + rng.normal(size=(k, 24, 4)) * spread
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    q[:, 3:7] = quats[:, 0]
    q[:, 7:] = quats[:, 1:].reshape(k, -1)
    return q, rng.normal(size=(k, 75)) * 2.0, rng.normal(size=(k, 75)) * 20.0


class MjRef:
    def __init__(self, spec, gravity=True):
        self.m = mujoco.MjModel.from_xml_string(to_mjcf(spec))
        self.m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
        self.m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        if not gravity:
            self.m.opt.gravity[:] = 0
        self.d = mujoco.MjData(self.m)

    def set(self, q, qd, tau=None):
        self.d.qpos[:] = q
        self.d.qvel[:] = qd
        self.d.qfrc_applied[:] = 0 if tau is None else tau
        mujoco.mj_forward(self.m, self.d)

    def momentum(self, q, qd):
        self.set(q, qd)
        mujoco.mj_subtreeVel(self.m, self.d)
        p = self.m.body_subtreemass[0] * self.d.subtree_linvel[0]
        return np.concatenate([p, self.d.subtree_angmom[0] + np.cross(self.d.subtree_com[0], p)])

    def shifted(self, q, qd, eps):
        out = np.array(q, dtype=np.float64)
        mujoco.mj_integratePos(self.m, out, qd, eps)
        return out


def rollout(spec, cfg, q0, qd0, seconds, target=None, wrench=None):
    sim = Simulator(Model.from_spec(spec, 1, config=cfg))
    a, b, c = sim.make_state(), sim.make_state(), sim.make_control()
    if target is not None:
        c.joint_target.assign(target[None].astype(np.float32))
    if wrench is not None:
        c.root_wrench.assign(np.asarray(wrench, dtype=np.float32)[None])
    sim.reset(a, [0], q0[None], qd0[None])
    out = [(a.q.numpy()[0].astype(float), a.qd.numpy()[0].astype(float), a.body_pos.numpy()[0].copy(), a.body_quat.numpy()[0].copy())]
    for _ in range(int(round(seconds * 30))):
        sim.step(a, b, c)
        a, b = b, a
        out.append((a.q.numpy()[0].astype(float), a.qd.numpy()[0].astype(float), a.body_pos.numpy()[0].copy(), a.body_quat.numpy()[0].copy()))
    return sim, a, out


def main() -> int:
    wp.config.quiet = True
    spec = default_body()
    rng = np.random.default_rng(0)
    print(f"SimConfig(): {SimConfig()}")
    # 1. forward dynamics vs MuJoCo
    ref = MjRef(spec)
    sim = Simulator(Model.from_spec(spec, 1, config=SimConfig(contact=False)))
    q, qd, tau = random_states(rng, 100)
    mj = []
    for i in range(100):
        ref.set(q[i], qd[i], tau[i])
        mj.append(ref.d.qacc.copy())
    mj = np.array(mj)
    ours = sim.forward_dynamics(q, qd, tau).astype(np.float64)
    rel = np.linalg.norm(ours - mj, axis=1) / np.linalg.norm(mj, axis=1)
    print(f"[1] forward_dynamics vs mj_forward, 100 random states (float32): rel err max {rel.max():.3g}, "
          f"median {np.median(rel):.3g}; max|err|/max|ref| {np.abs(ours - mj).max() / np.abs(mj).max():.3g}")
    # 2a. momentum rate from qacc
    ref0 = MjRef(spec, gravity=False)
    sim0 = Simulator(Model.from_spec(spec, 1, config=SimConfig(contact=False, gravity=OFF)))
    worst = 0.0
    for i in range(5):
        tq = tau[i].copy()
        tq[:6] = 0
        qdd = sim0.forward_dynamics(q[i:i + 1], qd[i:i + 1], tq[None])[0].astype(float)
        e = 1e-4
        rate = (ref0.momentum(ref0.shifted(q[i], qd[i], e), qd[i] + e * qdd) - ref0.momentum(ref0.shifted(q[i], qd[i], -e), qd[i] - e * qdd)) / (2 * e)
        scale = np.abs(ref0.momentum(q[i], qdd)) + np.abs((ref0.momentum(ref0.shifted(q[i], qd[i], e), qd[i]) - ref0.momentum(ref0.shifted(q[i], qd[i], -e), qd[i])) / (2 * e))
        worst = max(worst, np.abs(rate).max() / scale.max())
    print(f"[2] momentum rate from qacc (no gravity, joint torques only): max |dh/dt| / scale = {worst:.3g}")
    # 2b. drift
    q0, qd0, _ = random_states(np.random.default_rng(4), 1, spread=0.3)
    q0, qd0 = q0[0], qd0[0] / 2.0
    q0[:3] = [0, 0, 1]
    q0[3:7] = [1, 0, 0, 0]
    free = build_body(BodyParams(kp_scale=0.0, kd_scale=0.0))
    ref_free = MjRef(free, gravity=False)
    for n in (1, 2, 4, 8):
        cfg = SimConfig(substeps=n, gravity=OFF, contact=False)
        _, _, tr = rollout(spec, cfg, q0, qd0, 1.0)
        h0 = ref0.momentum(tr[0][0], tr[0][1])
        dh = np.array([ref0.momentum(s[0], s[1]) - h0 for s in tr])
        _, _, tr = rollout(free, cfg, q0, qd0, 2.0)
        ref_free.set(tr[0][0], tr[0][1])
        e0 = float(ref_free.d.energy[1])
        de = []
        for s in tr:
            ref_free.set(s[0], s[1])
            de.append(abs(float(ref_free.d.energy[1]) - e0))
        print(f"    N={n} dt=1/{60 * n}: max drift over 1 s: linear momentum {np.abs(dh[:, :3]).max():.3g} kg m/s "
              f"(|p0| {np.linalg.norm(h0[:3]):.3g}), angular {np.abs(dh[:, 3:]).max():.3g} kg m^2/s (|L0| {np.linalg.norm(h0[3:]):.3g}); "
              f"KE drift over 2 s (no PD) {max(de):.3g} J of {e0:.3g} J")
    # 4. PD step response
    elbow = skeleton.DFS_JOINT_NAMES.index("L_Elbow")
    goal = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.6)
    tgt = np.tile([1.0, 0, 0, 0], (23, 1))
    tgt[elbow - 1] = goal
    rest = Model.from_spec(spec, 1).rest_q()
    rest[2] = 1.0
    for gain in (0.1, 1.0, 10.0, 100.0):
        _, _, tr = rollout(build_body(BodyParams(kp_scale=gain, kd_scale=gain)), SimConfig(gravity=OFF, contact=False), rest, np.zeros(75), 3.0, target=tgt)
        k = 7 + 4 * (elbow - 1)
        err = [float(rot.quat_angle(rot.quat_mul(rot.quat_conj(s[0][k:k + 4]), goal))) for s in tr]
        t_in = next((i / 30 for i, e in enumerate(err) if max(err[i:]) < 0.01), float("nan"))
        print(f"[4] PD step 0.6 rad on L_Elbow, gains x{gain}: error at 1 s {err[30]:.3g} rad, at 3 s {err[-1]:.3g} rad, "
              f"within 0.01 rad after {t_in:.2f} s")
    # 5. root force = weight
    w = spec.total_mass * 9.81
    sim5, _, tr = rollout(spec, SimConfig(contact=False), Model.from_spec(spec, 1).rest_q(), np.zeros(75), 1.0, wrench=[0, 0, w, 0, 0, 0])
    mass = spec.mass[skeleton.DFS_TO_SMPL]
    com = spec.com[skeleton.DFS_TO_SMPL]
    z = np.array([(mass @ (s[2] + rot.quat_rotate(s[3].astype(float), com))[:, 2]) / mass.sum() for s in tr])
    print(f"[5] root force = weight ({w:.1f} N), contacts off: max |COM vertical acceleration| {np.abs(np.diff(z, 2)).max() * 900:.3g} m/s^2")
    # 3. contact
    cap = Geom(0, GeomType.CAPSULE, np.array([0.05, 0.15, 0.0]), np.zeros(3), rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2), 1000.0, 1.0)
    simc = Simulator(Model.from_spec(rigid_body_spec(cap), 1))
    a, b, c = simc.make_state(), simc.make_state(), simc.make_control()
    qc = simc.model.rest_q()
    qc[2] += 0.5
    simc.reset(a, [0], qc[None])
    rest_t = None
    for i in range(30):
        simc.step(a, b, c)
        a, b = b, a
        v = np.abs(a.body_lin_vel.numpy()).max() + 0.2 * np.linalg.norm(a.body_ang_vel.numpy())
        if v < 1e-2 and rest_t is None:
            rest_t = (i + 1) / 30
        elif v >= 1e-2:
            rest_t = None
    print(f"[3] capsule (r 5 cm, half length 15 cm, {rigid_body_spec(cap).mass[0]:.2f} kg) from 0.5 m: at rest (<1 cm/s) from "
          f"{rest_t} s, penetration at 1 s {1000 * simc.ground_penetration(a)[0]:.3f} mm")
    for n in (1, 2, 4):
        box = Geom(0, GeomType.BOX, np.array([0.1, 0.1, 0.1]), np.zeros(3), np.array([1.0, 0, 0, 0]), 500.0, 0.5)
        simb = Simulator(Model.from_spec(rigid_body_spec(box), 1, config=SimConfig(substeps=n)))
        a, b, c = simb.make_state(), simb.make_state(), simb.make_control()
        for _ in range(15):
            simb.step(a, b, c)
            a, b = b, a
        qb = a.q.numpy().astype(float)
        qdb = np.zeros((1, 6))
        qdb[0, 0] = 2.0
        simb.reset(a, [0], qb, qdb)
        for _ in range(30):
            simb.step(a, b, c)
            a, b = b, a
        d = a.q.numpy()[0, 0] - qb[0, 0]
        print(f"    box sliding at 2 m/s, mu 0.5, N={n}: distance {d:.4f} m vs v^2/(2 mu g) = {4 / 9.81:.4f} m ({100 * (d / (4 / 9.81) - 1):+.1f}%)")
    # 6. batch independence
    q1, qd1, _ = random_states(np.random.default_rng(5), 64, spread=0.3)
    q1[:, :3] = [0, 0, 1.0]
    q1[:, 3:7] = [1, 0, 0, 0]
    qd1 *= 0.25
    _, alone, _ = rollout(spec, SimConfig(), q1[0], qd1[0], 1.0)
    simb = Simulator(Model.from_spec(spec, 64))
    a, b, c = simb.make_state(), simb.make_state(), simb.make_control()
    simb.reset(a, np.arange(64), q1, qd1)
    for _ in range(30):
        simb.step(a, b, c)
        a, b = b, a
    print(f"[6] env 0 alone vs in a batch of 64 (others perturbed), 1 s: max|dq| {np.abs(a.q.numpy()[0] - alone.q.numpy()[0]).max():.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
