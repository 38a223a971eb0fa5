"""Forward dynamics against MuJoCo, conservation laws and quaternion-order boundaries."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from warp_physdiff.body import skeleton
from warp_physdiff.body.mjcf import to_mjcf
from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator


def _random_states(rng, k, nb=24):
    q = np.zeros((k, 7 + 4 * (nb - 1)))
    q[:, :3] = rng.normal(size=(k, 3))
    quats = rng.normal(size=(k, nb, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    q[:, 3:7] = quats[:, 0]
    q[:, 7:] = quats[:, 1:].reshape(k, -1)
    qd = rng.normal(size=(k, 6 + 3 * (nb - 1))) * 2.0
    tau = rng.normal(size=(k, 6 + 3 * (nb - 1))) * 20.0
    return q, qd, tau


@pytest.fixture(scope="module")
def mj():
    spec = default_body()
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    return m


@pytest.fixture(scope="module")
def sim100():
    return Simulator(Model.from_spec(default_body(), num_envs=1, config=SimConfig(contact=False)))


def test_layout_matches_mujoco(mj):
    assert mj.nq == 99 and mj.nv == 75 and mj.nbody == 25
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, mj.nbody)]
    assert tuple(names) == skeleton.DFS_JOINT_NAMES
    model = Model.from_spec(default_body(), num_envs=1)
    np.testing.assert_array_equal(model.body_order, skeleton.DFS_TO_SMPL)


def test_forward_dynamics_matches_mujoco(mj, sim100):
    rng = np.random.default_rng(0)
    q, qd, tau = _random_states(rng, 100)
    d = mujoco.MjData(mj)
    ref = np.zeros((100, 75))
    for i in range(100):
        d.qpos[:] = q[i]
        d.qvel[:] = qd[i]
        d.qfrc_applied[:] = tau[i]
        mujoco.mj_forward(mj, d)
        ref[i] = d.qacc
    # MuJoCo normalizes quaternions inside mj_forward; ours does too
    out = sim100.forward_dynamics(q, qd, tau).astype(np.float64)
    rel = np.linalg.norm(out - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert rel.max() <= 1e-4, rel.max()
    np.testing.assert_allclose(out, ref, rtol=1e-3, atol=1e-4 * np.abs(ref).max())


def test_forward_dynamics_torch_and_errors(sim100):
    import torch

    rng = np.random.default_rng(1)
    q, qd, tau = _random_states(rng, 3)
    a = sim100.forward_dynamics(q, qd, tau)
    b = sim100.forward_dynamics(torch.tensor(q), torch.tensor(qd), torch.tensor(tau))
    assert isinstance(b, torch.Tensor) and b.shape == (3, 75)
    np.testing.assert_allclose(b.numpy(), a, rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="qd"):
        sim100.forward_dynamics(q, qd[:, :74], tau)
    with pytest.raises(ValueError, match="q"):
        sim100.forward_dynamics(q[:, :98], qd, tau)
    with pytest.raises(ValueError, match="tau"):
        sim100.forward_dynamics(q, qd, tau.astype(np.int64))
    with pytest.raises(ValueError, match="device"):
        sim100.forward_dynamics(torch.tensor(q, device="meta"), torch.tensor(qd, device="meta"), torch.tensor(tau, device="meta"))


def test_body_pose_quaternion_order_and_fk():
    """Body poses are w-x-y-z and agree with the foundation's forward kinematics (SMPL order)."""
    spec = default_body()
    model = Model.from_spec(spec, num_envs=2)
    sim = Simulator(model)
    s = sim.make_state()
    rng = np.random.default_rng(2)
    q, qd, _ = _random_states(rng, 2)
    sim.reset(s, [0, 1], q, qd)
    pos = s.body_pos.numpy()
    quat = s.body_quat.numpy()
    joint_quat_dfs = np.concatenate([q[:, None, 3:7], q[:, 7:].reshape(2, 23, 4)], axis=1)
    joint_quat_smpl = joint_quat_dfs[:, skeleton.SMPL_TO_DFS]
    from warp_physdiff.motion.motion import forward_kinematics

    joints, glob = forward_kinematics(q[:, :3], joint_quat_smpl, spec.offsets)
    np.testing.assert_allclose(pos, joints[:, skeleton.DFS_TO_SMPL], atol=1e-5)
    np.testing.assert_allclose(rot.quat_canonical(quat), rot.quat_canonical(glob[:, skeleton.DFS_TO_SMPL]), atol=1e-5)
    # world angular velocity of the root = R(q) * body-frame angular velocity
    w = s.body_ang_vel.numpy()[:, 0]
    np.testing.assert_allclose(w, rot.quat_rotate(q[:, 3:7], qd[:, 3:6]), atol=1e-5)
    np.testing.assert_allclose(s.body_lin_vel.numpy()[:, 0], qd[:, :3], atol=1e-5)


def test_pose_conversions_and_finite_difference_velocity(mj):
    import torch

    from warp_physdiff.sim import pose_from_q, q_from_pose, qd_from_q_pair

    rng = np.random.default_rng(6)
    q0, qd, _ = _random_states(rng, 4)
    root, quat = pose_from_q(q0)
    assert root.shape == (4, 3) and quat.shape == (4, 24, 4)
    np.testing.assert_allclose(quat[:, skeleton.DFS_TO_SMPL].reshape(4, 96), q0[:, 3:])
    np.testing.assert_allclose(q_from_pose(root, quat), q0, atol=1e-12)
    np.testing.assert_allclose(q_from_pose(torch.tensor(root), torch.tensor(quat)).numpy(), q0, atol=1e-12)
    dt = 1e-3
    q1 = np.stack([q0[i].copy() for i in range(4)])
    for i in range(4):
        mujoco.mj_integratePos(mj, q1[i], qd[i], dt)
    ours = qd_from_q_pair(q0, q1, dt)
    ref = np.zeros_like(ours)
    for i in range(4):
        mujoco.mj_differentiatePos(mj, ref[i], dt, q0[i], q1[i])
    np.testing.assert_allclose(ours, ref, atol=1e-8)
    np.testing.assert_allclose(ours, qd, atol=1e-6)
    with pytest.raises(ValueError, match="joint_quat"):
        q_from_pose(root, quat[:, :23])
    with pytest.raises(ValueError, match="dt"):
        qd_from_q_pair(q0, q1, 0.0)
