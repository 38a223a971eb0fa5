"""Joints-to-rotations IK (warp_physdiff.motion.ik)."""

import numpy as np
import pytest
import torch

from warp_physdiff.body import skeleton
from warp_physdiff.motion import ik
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion, forward_kinematics

N = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}
LEAVES = ("Head", "L_Foot", "R_Foot", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand")


def _natural_pose_motion(T=40, seed=0):
    """Plausible random poses: moderate rotations, knees/elbows bent the anatomical way."""
    rng = np.random.default_rng(seed)
    rv = rng.normal(scale=0.35, size=(T, 24, 3))
    for k in ("L_Knee", "R_Knee"):
        rv[:, N[k]] = [0, 1, 0] * rng.uniform(0.2, 1.8, size=(T, 1))
    rv[:, N["L_Elbow"]] = [0, 0, -1] * rng.uniform(0.2, 1.8, size=(T, 1))
    rv[:, N["R_Elbow"]] = [0, 0, 1] * rng.uniform(0.2, 1.8, size=(T, 1))
    for k in LEAVES:
        rv[:, N[k]] = 0.0
    root = rng.normal(size=(T, 3))
    return root, rot.quat_from_rotvec(rv)


def test_rest_pose_gives_identity():
    P = skeleton.rest_joint_positions()[None, :22] + [0.1, -0.2, 0.9]
    root, q = ik.ik_from_joints(P)
    np.testing.assert_allclose(np.abs(q[..., 0]), 1.0, atol=1e-12)
    np.testing.assert_allclose(root[0], [0.1, -0.2, 0.9], atol=1e-12)


def test_recovers_forward_kinematics_exactly():
    root, q = _natural_pose_motion()
    P, _ = forward_kinematics(root, q)
    r2, q2 = ik.ik_from_joints(P[:, :22])
    P2, _ = forward_kinematics(r2, q2)
    np.testing.assert_allclose(P2[:, :22], P[:, :22], atol=1e-9)
    # knees come back as hinges: rotation axis near the lateral (Y) axis (SMPL's rest leg is not
    # straight, so the bend plane is tilted a little)
    for k in ("L_Knee", "R_Knee"):
        rv = rot.quat_to_rotvec(q2[:, N[k]])
        cos = rv[:, 1] / np.linalg.norm(rv, axis=-1)
        assert cos.min() > np.cos(np.deg2rad(25.0))  # measured: within 21 degrees


def test_leaves_take_the_parents_twist_and_signs_are_continuous():
    root, q = _natural_pose_motion(T=60, seed=1)
    P, _ = forward_kinematics(root, q)
    noisy = P[:, :22] + np.random.default_rng(2).normal(scale=0.02, size=(60, 22, 3))
    _, q2 = ik.ik_from_joints(noisy)
    for k in LEAVES:
        np.testing.assert_allclose(np.abs(q2[:, N[k], 0]), 1.0, atol=1e-12)
    assert np.all((q2[1:] * q2[:-1]).sum(-1) >= 0)


def test_batched_torch_float32_matches_numpy():
    root, q = _natural_pose_motion(T=20, seed=3)
    P, _ = forward_kinematics(root, q)
    x = np.stack([P[:, :22], P[:, :22] + 0.01]).reshape(2, 1, 20, 22, 3)
    r_t, q_t = ik.ik_from_joints(torch.as_tensor(x, dtype=torch.float32), device="cpu")
    assert r_t.shape == (2, 1, 20, 3) and q_t.shape == (2, 1, 20, 24, 4) and q_t.dtype == torch.float32
    r_n, q_n = ik.ik_from_joints(x)
    P_t, _ = forward_kinematics(r_t.double().numpy(), q_t.double().numpy())
    P_n, _ = forward_kinematics(r_n, q_n)
    np.testing.assert_allclose(P_t, P_n, atol=2e-5)


def test_noisy_joints_error_is_below_the_noise():
    """2 cm of joint noise per axis (mean 3.2 cm per joint): the solved joints stay closer to the
    clean ones than the noisy input is (measured 30 mm on corpus motions)."""
    root, q = _natural_pose_motion(T=200, seed=4)
    P, _ = forward_kinematics(root, q)
    rng = np.random.default_rng(5)
    noisy = P[:, :22] + rng.normal(scale=0.02, size=(200, 22, 3))
    r2, q2 = ik.ik_from_joints(noisy)
    P2, _ = forward_kinematics(r2, q2)
    err_in = np.linalg.norm(noisy - P[:, :22], axis=-1).mean()
    err_out = np.linalg.norm(P2[:, :22] - P[:, :22], axis=-1).mean()
    assert err_out < err_in
    assert err_out < 0.036


def test_other_proportions_match_bone_directions():
    """Joints of a skeleton 10 % larger, follow="none": every bone keeps its direction."""
    root, q = _natural_pose_motion(T=10, seed=6)
    P, _ = forward_kinematics(root, q, np.asarray(skeleton.REST_OFFSETS) * 1.1)
    r2, q2 = ik.ik_from_joints(P[:, :22], config=ik.IKConfig(follow="none"))
    P2, _ = forward_kinematics(r2, q2)
    for c in (N["L_Knee"], N["L_Ankle"], N["L_Elbow"], N["R_Wrist"], N["Head"]):
        p = skeleton.SMPL_PARENTS[c]
        a = P[:, c] - P[:, p]
        b = P2[:, c] - P2[:, p]
        cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        assert cos.min() > np.cos(np.deg2rad(1e-4))


def test_refinement_iterations_reduce_error():
    root, q = _natural_pose_motion(T=30, seed=7)
    P, _ = forward_kinematics(root, q, np.asarray(skeleton.REST_OFFSETS) * 1.1)
    errs = []
    for it in (0, 10):
        r2, q2 = ik.ik_from_joints(P[:, :22], config=ik.IKConfig(iterations=it))
        P2, _ = forward_kinematics(r2, q2)
        errs.append(np.linalg.norm(P2[:, :22] - P[:, :22], axis=-1).mean())
    assert errs[1] < errs[0]


def test_ik_motion_and_validation():
    root, q = _natural_pose_motion(T=5)
    P, _ = forward_kinematics(root, q)
    m = ik.ik_motion(P[:, :22], fps=20.0, name="x")
    assert isinstance(m, Motion) and m.fps == 20.0 and m.num_frames == 5
    with pytest.raises(ValueError, match="joints"):
        ik.ik_from_joints(np.zeros((5, 24, 3)))
    bad = P[:, :22].copy()
    bad[3, 4, 0] = np.inf
    with pytest.raises(ValueError, match="frame 3"):
        ik.ik_from_joints(bad)


def test_degenerate_and_wild_inputs_stay_finite():
    """A denoiser's x0 can be anything: collapsed joints or random points still give unit rotations."""
    for x in (np.zeros((3, 22, 3)), np.random.default_rng(8).normal(size=(50, 22, 3))):
        root, q = ik.ik_from_joints(x)
        assert np.isfinite(root).all() and np.isfinite(q).all()
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-9)
    r32, q32 = ik.ik_from_joints(torch.zeros(2, 5, 22, 3))
    assert torch.isfinite(q32).all()


def test_level_forward_kinematics_matches_the_reference():
    root, q = _natural_pose_motion(T=7, seed=9)
    ref, _ = forward_kinematics(root, q)
    off = torch.as_tensor(np.array(skeleton.REST_OFFSETS))
    got = ik.forward_kinematics_levels(torch.as_tensor(root), torch.as_tensor(q), off)
    np.testing.assert_allclose(got.numpy(), ref, atol=1e-12)


def test_twist_does_not_jump_when_an_elbow_straightens():
    """An arm with a twisted shoulder, elbow bent 90 degrees, then straight from one frame to the
    next: the upper arm's twist is held from the bent frames instead of jumping to the parent's."""
    T = 30
    q = rot.quat_identity((T, 24))
    q[:, N["L_Shoulder"]] = rot.quat_from_rotvec(np.array([0.2, 1.0, -1.1]))  # arm down-forward, twisted
    bend = np.where(np.arange(T) < 14, np.pi / 2, 0.0)
    q[:, N["L_Elbow"]] = rot.quat_from_axis_angle(np.array([0.0, 0.0, -1.0]), bend)
    P, _ = forward_kinematics(np.zeros((T, 3)), q)
    jumps = {}
    for sigma in (0.0, 4.0):
        _, q2 = ik.ik_from_joints(P[:, :22], config=ik.IKConfig(twist_smooth_frames=sigma))
        d = rot.quat_angle(rot.quat_mul(rot.quat_conj(q2[:-1, N["L_Shoulder"]]), q2[1:, N["L_Shoulder"]]))
        jumps[sigma] = np.degrees(d.max())
    # measured: 61.9 degrees in one frame without the temporal fill (the twist snaps to the parent's
    # axis), 8.2 with it (SMPL's rest arm is bent by ~7 degrees, so the straight arm's own bend plane
    # still counts a little)
    assert jumps[0.0] > 45.0
    assert jumps[4.0] < 12.0
