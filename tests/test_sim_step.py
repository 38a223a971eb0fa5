"""Stepping: conservation, stable PD, root wrench, batch independence, NaN flags, reset, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from warp_physdiff.body import skeleton
from warp_physdiff.body.mjcf import to_mjcf
from warp_physdiff.body.spec import BodyParams, build_body, default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator

NO_GRAVITY = (0.0, 0.0, 0.0)


def _random_pose(rng, spread=0.3):
    q = np.zeros(99)
    q[2] = 1.0
    q[3] = 1.0
    quats = np.tile([1.0, 0, 0, 0], (23, 1)) + rng.normal(size=(23, 4)) * spread
    q[7:] = (quats / np.linalg.norm(quats, axis=1, keepdims=True)).ravel()
    return q


class _MjMomentum:
    """Total linear momentum and angular momentum about the world origin from MuJoCo (float64)."""

    def __init__(self, spec):
        self.m = mujoco.MjModel.from_xml_string(to_mjcf(spec))
        self.m.opt.gravity[:] = 0.0
        self.m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        self.d = mujoco.MjData(self.m)
        self.mass = self.m.body_subtreemass[0]

    def momentum(self, q, qd):
        d = self.d
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_forward(self.m, d)
        mujoco.mj_subtreeVel(self.m, d)
        p = self.mass * d.subtree_linvel[0]
        return np.concatenate([p, d.subtree_angmom[0] + np.cross(d.subtree_com[0], p)])

    def kinetic_energy(self, q, qd):
        self.d.qpos[:] = q
        self.d.qvel[:] = qd
        mujoco.mj_forward(self.m, self.d)
        return float(self.d.energy[1])

    def shifted(self, q, qd, eps):
        out = np.array(q, dtype=np.float64)
        mujoco.mj_integratePos(self.m, out, qd, eps)
        return out


def _run(spec, config, q0, qd0, seconds, target=None, wrench=None):
    sim = Simulator(Model.from_spec(spec, num_envs=1, config=config))
    a, b = sim.make_state(), sim.make_state()
    c = sim.make_control()
    if target is not None:
        c.joint_target.assign(target[None].astype(np.float32))
    if wrench is not None:
        c.root_wrench.assign(np.asarray(wrench, dtype=np.float32)[None])
    sim.reset(a, [0], q0[None], qd0[None])
    traj = [(a.q.numpy()[0].astype(np.float64), a.qd.numpy()[0].astype(np.float64))]
    for _ in range(int(round(seconds * 30))):
        sim.step(a, b, c)
        a, b = b, a
        traj.append((a.q.numpy()[0].astype(np.float64), a.qd.numpy()[0].astype(np.float64)))
    return sim, traj


def test_momentum_rate_from_qacc_is_zero():
    spec = default_body()
    mj = _MjMomentum(spec)
    sim = Simulator(Model.from_spec(spec, 1, config=SimConfig(gravity=NO_GRAVITY, contact=False)))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = _random_pose(rng, spread=1.0)
        q[:3] = rng.normal(size=3)
        qd = rng.normal(size=75)
        tau = rng.normal(size=75) * 20.0
        tau[:6] = 0.0  # joint torques only: internal forces
        qdd = sim.forward_dynamics(q[None], qd[None], tau[None])[0].astype(np.float64)
        eps = 1e-4
        rate = (mj.momentum(mj.shifted(q, qd, eps), qd + eps * qdd) - mj.momentum(mj.shifted(q, qd, -eps), qd - eps * qdd)) / (2 * eps)
        # scale: the two terms J qdd and dJ/dt qd that must cancel
        scale = np.abs(mj.momentum(q, qdd)) + np.abs((mj.momentum(mj.shifted(q, qd, eps), qd) - mj.momentum(mj.shifted(q, qd, -eps), qd)) / (2 * eps))
        assert np.all(np.abs(rate) <= 1e-4 * scale.max()), (rate, scale)


def test_momentum_and_energy_drift_shrink_with_dt():
    spec_pd = default_body()
    spec_free = build_body(BodyParams(kp_scale=0.0, kd_scale=0.0))  # no PD: energy conserved
    mj = _MjMomentum(spec_pd)
    rng = np.random.default_rng(4)
    q0 = _random_pose(rng)
    qd0 = rng.normal(size=75)
    mom_drift, ke_drift = [], []
    for n in (1, 2, 4, 8):
        cfg = SimConfig(substeps=n, gravity=NO_GRAVITY, contact=False)
        _, traj = _run(spec_pd, cfg, q0, qd0, 1.0)
        p0 = mj.momentum(*traj[0])
        mom_drift.append(max(np.abs(mj.momentum(*s) - p0).max() for s in traj))
        _, traj = _run(spec_free, cfg, q0, qd0, 2.0)
        e0 = mj.kinetic_energy(*traj[0])
        ke_drift.append(max(abs(mj.kinetic_energy(*s) - e0) for s in traj))
    mom_drift, ke_drift = np.array(mom_drift), np.array(ke_drift)
    print("momentum drift over 1 s (N=1,2,4,8):", mom_drift, "KE drift over 2 s [J]:", ke_drift)
    assert np.all(np.diff(mom_drift) < 0) and np.all(np.diff(ke_drift) < 0)
    # first order in dt: halving dt at least roughly halves the drift
    assert ke_drift[0] / ke_drift[-1] > 4.0
    assert mom_drift[0] / mom_drift[-1] > 4.0


def test_pd_step_response_settles_over_gain_sweep():
    elbow = skeleton.DFS_JOINT_NAMES.index("L_Elbow")
    goal = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.6)
    target = np.tile([1.0, 0.0, 0.0, 0.0], (23, 1))
    target[elbow - 1] = goal
    q0 = np.zeros(99)
    q0[2] = 1.0
    q0[3] = 1.0
    q0[7::4] = 1.0
    for gain in (0.1, 1.0, 10.0, 100.0):
        spec = build_body(BodyParams(kp_scale=gain, kd_scale=gain))
        _, traj = _run(spec, SimConfig(gravity=NO_GRAVITY, contact=False), q0, np.zeros(75), 3.0, target=target)
        k = 7 + 4 * (elbow - 1)
        qs = np.array([s[0][k:k + 4] for s in traj])
        assert np.all(np.isfinite(qs))
        err = rot.quat_angle(rot.quat_mul(rot.quat_conj(qs), goal))
        assert err[-1] < 2e-3, (gain, err[-1])
        assert err[-10:].max() < 5e-3, (gain, err[-10:])


def test_root_force_equal_to_weight_holds_the_com():
    spec = default_body()
    weight = spec.total_mass * 9.81
    cfg = SimConfig(contact=False)
    model = Model.from_spec(spec, 1, config=cfg)
    q0 = model.rest_q()
    sim, traj = _run(spec, cfg, q0, np.zeros(75), 1.0, wrench=[0, 0, weight, 0, 0, 0])
    a, b = sim.make_state(), sim.make_state()
    com_z = []
    mass = spec.mass[skeleton.DFS_TO_SMPL]
    com = spec.com[skeleton.DFS_TO_SMPL]
    for q, qd in traj:
        sim.reset(a, [0], q[None], qd[None])
        pos = a.body_pos.numpy()[0].astype(np.float64)
        quat = a.body_quat.numpy()[0].astype(np.float64)
        c = pos + rot.quat_rotate(quat, com)
        com_z.append((mass @ c[:, 2]) / mass.sum())
    com_z = np.array(com_z)
    acc = np.diff(com_z, 2) * 30.0 ** 2
    assert np.abs(acc).max() < 1e-3, np.abs(acc).max()


def test_env_is_independent_of_its_batch():
    spec = default_body()
    rng = np.random.default_rng(5)
    q0 = _random_pose(rng)
    qd0 = rng.normal(size=75) * 0.5
    tgt = rng.normal(size=(23, 4)) * 0.2 + [1.0, 0, 0, 0]
    _, alone = _run(spec, SimConfig(), q0, qd0, 1.0, target=tgt / np.linalg.norm(tgt, axis=1, keepdims=True))
    n = 64
    sim = Simulator(Model.from_spec(spec, n))
    a, b = sim.make_state(), sim.make_state()
    c = sim.make_control()
    qs = np.stack([q0] + [_random_pose(rng) for _ in range(n - 1)])
    qds = np.concatenate([qd0[None], rng.normal(size=(n - 1, 75))])
    tg = np.tile([1.0, 0, 0, 0], (n, 23, 1)) + rng.normal(size=(n, 23, 4)) * 0.3
    tg[0] = tgt
    tg = tg / np.linalg.norm(tg, axis=-1, keepdims=True)
    tg[7, 3] = np.nan  # one env with a non-finite target
    c.joint_target.assign(tg.astype(np.float32))
    sim.reset(a, np.arange(n), qs, qds)
    for k in range(30):
        sim.step(a, b, c)
        a, b = b, a
        np.testing.assert_allclose(a.q.numpy()[0], alone[k + 1][0], atol=1e-6, rtol=0)
        np.testing.assert_allclose(a.qd.numpy()[0], alone[k + 1][1], atol=1e-6 * max(1.0, np.abs(alone[k + 1][1]).max()), rtol=0)
    flags = a.nonfinite.numpy()
    assert flags[7] == 1 and flags.sum() == 1
    good = np.delete(np.arange(n), 7)
    assert np.all(np.isfinite(a.q.numpy()[good]))
    # the flag is sticky until the env is reset; reset clears it and leaves the others alone
    before = a.q.numpy()[good].copy()
    tg[7, 3] = [1.0, 0, 0, 0]
    c.joint_target.assign(tg.astype(np.float32))
    sim.reset(a, np.array([7]), qs[7:8])
    assert a.nonfinite.numpy().sum() == 0
    np.testing.assert_array_equal(a.q.numpy()[good], before)
    sim.step(a, b, c)
    assert b.nonfinite.numpy().sum() == 0


def test_reset_mask_torch_views_and_errors():
    import torch

    sim = Simulator(Model.from_spec(default_body(), 4))
    s = sim.make_state()
    c = sim.make_control()
    q = np.tile(sim.model.rest_q(), (2, 1))
    q[:, 2] = 2.0
    sim.reset(s, np.array([True, False, True, False]), torch.tensor(q))
    t = s.torch()
    assert t.q.shape == (4, 99) and t.qd.shape == (4, 75) and t.body_pos.shape == (4, 24, 3)
    assert t.body_quat.shape == (4, 24, 4) and t.nonfinite.shape == (4,)
    np.testing.assert_allclose(t.q[:, 2].numpy(), [2.0, sim.model.rest_height, 2.0, sim.model.rest_height], rtol=1e-6)
    np.testing.assert_allclose(t.body_pos[:, 0, 2].numpy(), t.q[:, 2].numpy())
    # zero copy: writes through the torch view reach the Warp array
    c.torch().root_wrench[1, 2] = 5.0
    assert c.root_wrench.numpy()[1, 2] == 5.0
    assert c.torch().joint_target.shape == (4, 23, 4)
    np.testing.assert_array_equal(c.joint_target.numpy()[..., 0], 1.0)
    with pytest.raises(ValueError, match=r"q: expected shape \(2, 99\)"):
        sim.reset(s, [0, 1], q[:, :98])
    with pytest.raises(ValueError, match="qd"):
        sim.reset(s, [0, 1], q, np.zeros((2, 74)))
    with pytest.raises(ValueError, match="envs"):
        sim.reset(s, [0, 9], q)
    with pytest.raises(ValueError, match="envs"):
        sim.reset(s, np.array([True, False]), q)
    with pytest.raises(ValueError, match="finite"):
        sim.reset(s, [0, 1], np.full((2, 99), np.nan))
    with pytest.raises(ValueError, match="quaternions"):
        sim.reset(s, [0, 1], np.zeros((2, 99)))
    other = Simulator(Model.from_spec(default_body(), 2))
    with pytest.raises(ValueError, match="state_in"):
        sim.step(other.make_state(), s, c)
    with pytest.raises(ValueError, match="control"):
        sim.step(s, sim.make_state(), other.make_control())
    with pytest.raises(ValueError, match="state_out"):
        sim.step(s, s, c)
    with pytest.raises(ValueError, match="num_envs"):
        Model.from_spec(default_body(), 0)
    with pytest.raises(ValueError, match="device"):
        Model.from_spec(default_body(), 1, device="tpu")
    with pytest.raises(ValueError, match="substeps"):
        SimConfig(substeps=0)
