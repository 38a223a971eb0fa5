"""Imitation reward against hand-computed numbers, and the observation's layout and invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from warp_physdiff.imitation.library import MotionLibrary
from warp_physdiff.imitation.observation import FRAME_OBS_DIM, SELF_OBS_DIM, imitation_observation, observation_dim
from warp_physdiff.imitation.reward import RewardConfig, imitation_reward, rotation_angle_sq
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion


def _rand_quat(g, *shape):
    return rot.quat_normalize(torch.randn(*shape, 4, generator=g, dtype=torch.float64))


def _ref(g, B=2):
    return dict(local_quat=_rand_quat(g, B, 23), joint_vel=torch.randn(B, 23, 3, generator=g, dtype=torch.float64),
                body_pos=torch.randn(B, 24, 3, generator=g, dtype=torch.float64), body_quat=_rand_quat(g, B, 24))


def _reward(sim, ref, wrench=None):
    return imitation_reward(sim["local_quat"], ref["local_quat"], sim["joint_vel"], ref["joint_vel"],
                            sim["body_pos"], ref["body_pos"], sim["body_quat"], ref["body_quat"], wrench)


def test_rotation_angle_sq_matches_scipy_and_is_sign_invariant():
    g = torch.Generator().manual_seed(0)
    a, b = _rand_quat(g, 50), _rand_quat(g, 50)
    ref = (Rotation.from_quat(rot.wxyz_to_xyzw(a).numpy()) * Rotation.from_quat(rot.wxyz_to_xyzw(b).numpy()).inv()).magnitude()
    np.testing.assert_allclose(rotation_angle_sq(a, b).numpy(), ref**2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rotation_angle_sq(a, -b).numpy(), ref**2, rtol=1e-9, atol=1e-12)


def test_reward_is_one_on_the_reference():
    g = torch.Generator().manual_seed(1)
    ref = _ref(g)
    sim = {k: v.clone() for k, v in ref.items()}
    sim["body_quat"] = -sim["body_quat"]  # the same rotations
    r, terms = _reward(sim, ref, torch.zeros(2, 6, dtype=torch.float64))
    torch.testing.assert_close(r, torch.ones(2, dtype=torch.float64), rtol=0, atol=1e-12)


def _perturbed(seed):
    """imitation_reward's (sim, ref) argument pairs for a reference and a perturbed copy, a zero wrench, and the paper's reward of them."""
    g = torch.Generator().manual_seed(seed)
    ref = _ref(g)
    sim = {k: v + 0.01 * torch.randn(v.shape, generator=g, dtype=v.dtype) for k, v in ref.items()}
    w = torch.zeros(2, 6, dtype=torch.float64)
    base, terms = _reward(sim, ref, w)
    assert "foot_slip_penalty" not in terms and "foot_skate_penalty" not in terms
    pairs = [x for k in ("local_quat", "joint_vel", "body_pos", "body_quat") for x in (sim[k], ref[k])]
    return pairs, w, base


def test_foot_slip_penalty_is_subtracted_only_when_on():
    pairs, w, base = _perturbed(2)
    slip = torch.tensor([0.04, 0.25], dtype=torch.float64)
    on = RewardConfig(foot_slip_penalty=2.0)
    r, t = imitation_reward(*pairs, w, on, foot_slip=slip)
    torch.testing.assert_close(r, base - 2.0 * slip, rtol=0, atol=1e-12)
    torch.testing.assert_close(t["foot_slip_penalty"], 2.0 * slip)
    # off (weight 0, the default) or no slip given: the reward is the paper's, bitwise
    r0, _ = imitation_reward(*pairs, w, RewardConfig(), foot_slip=slip)
    assert torch.equal(r0, base)
    with pytest.raises(ValueError, match="foot_slip_penalty"):
        RewardConfig(foot_slip_penalty=-1.0)


def test_foot_skate_penalty_is_subtracted_only_when_on_and_adds_to_the_slip_penalty():
    pairs, w, base = _perturbed(3)
    slip = torch.tensor([0.04, 0.25], dtype=torch.float64)
    skate = torch.tensor([0.05, 0.3], dtype=torch.float64)
    on = RewardConfig(foot_skate_penalty=1.5)
    r, t = imitation_reward(*pairs, w, on, foot_slip=slip, foot_skate=skate)
    torch.testing.assert_close(r, base - 1.5 * skate, rtol=0, atol=1e-12)  # the slip weight is 0
    assert "foot_slip_penalty" not in t
    torch.testing.assert_close(t["foot_skate_penalty"], 1.5 * skate)
    both = RewardConfig(foot_slip_penalty=2.0, foot_skate_penalty=1.5)
    r2, _ = imitation_reward(*pairs, w, both, foot_slip=slip, foot_skate=skate)
    torch.testing.assert_close(r2, base - 2.0 * slip - 1.5 * skate, rtol=0, atol=1e-12)
    r0, t0 = imitation_reward(*pairs, w, RewardConfig(), foot_skate=skate)
    assert torch.equal(r0, base) and "foot_skate_penalty" not in t0
    for name, bad in (("foot_skate_penalty", -0.5), ("skate_contact_height", -0.01), ("foot_skate_penalty", "1")):
        with pytest.raises(ValueError, match=name):
            RewardConfig(**{name: bad})


def test_reward_hand_computed():
    g = torch.Generator().manual_seed(2)
    ref = _ref(g, B=1)
    sim = {k: v.clone() for k, v in ref.items()}
    x = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    # one local joint off by 0.1 rad; one joint 0.1 m away; one joint velocity off by 1 rad/s;
    # two bodies' world rotations off by 0.2 rad
    sim["local_quat"][0, 5] = rot.quat_mul(rot.quat_from_axis_angle(x, 0.1), ref["local_quat"][0, 5])
    sim["body_pos"][0, 7] += torch.tensor([0.0, 0.1, 0.0], dtype=torch.float64)
    sim["joint_vel"][0, 3] += x
    for b in (0, 9):
        sim["body_quat"][0, b] = rot.quat_mul(ref["body_quat"][0, b], rot.quat_from_axis_angle(x, 0.2))
    wrench = torch.full((1, 6), 0.5, dtype=torch.float64)
    r, t = _reward(sim, ref, wrench)
    expect = 0.6 * math.exp(-60 * 0.01) + 0.1 * math.exp(-0.2 * 1.0) + 0.2 * math.exp(-100 * 0.01) \
        + 0.1 * math.exp(-40 * 0.08) - 0.1 * 0.25
    assert r.item() == pytest.approx(expect, abs=1e-9)
    assert t["err_pose"].item() == pytest.approx(0.01) and t["err_rot"].item() == pytest.approx(0.08)
    assert t["wrench_penalty"].item() == pytest.approx(0.025)
    r2, _ = _reward(sim, ref)
    assert r2.item() == pytest.approx(expect + 0.025, abs=1e-9)
    cfg = RewardConfig(w_pose=1.0, w_vel=0.0, w_pos=0.0, w_rot=0.0)
    r3, _ = imitation_reward(sim["local_quat"], ref["local_quat"], sim["joint_vel"], ref["joint_vel"],
                             sim["body_pos"], ref["body_pos"], sim["body_quat"], ref["body_quat"], config=cfg)
    assert r3.item() == pytest.approx(math.exp(-0.6), abs=1e-9)
    cfg = RewardConfig(w_pose=0.0, w_vel=0.0, w_pos=1.0, w_rot=0.0, joint_mean=True)
    r4, t4 = imitation_reward(sim["local_quat"], ref["local_quat"], sim["joint_vel"], ref["joint_vel"],
                              sim["body_pos"], ref["body_pos"], sim["body_quat"], ref["body_quat"], config=cfg)
    assert t4["err_pos"].item() == pytest.approx(0.01 / 24) and r4.item() == pytest.approx(math.exp(-100 * 0.01 / 24))


def _lib():
    T = 6
    t = np.arange(T) / 30.0
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.5 + 0.4 * t)
    q[:, 4] = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), 1.0 * t)
    root = np.stack([t, 0.3 * t, np.full(T, 0.9)], -1)
    return MotionLibrary([Motion(30.0, root, q)])


def test_observation_layout_and_zero_differences_on_the_reference():
    assert observation_dim(1) == 790 and observation_dim(2) == 790 + FRAME_OBS_DIM and SELF_OBS_DIM == 358
    lib = _lib()
    d = lib.frames(torch.zeros(2, dtype=torch.long), torch.tensor([1, 2]))
    obs = imitation_observation(d.body_pos, d.body_quat, d.body_lin_vel, d.body_ang_vel, [d])
    assert obs.shape == (2, 790) and obs.dtype == torch.float32
    assert obs[0, 0].item() == pytest.approx(0.9)
    f = obs[:, SELF_OBS_DIM:]
    assert f[:, :72].abs().max() < 1e-6  # position differences
    six = f[:, 144:288].reshape(2, 24, 6)
    torch.testing.assert_close(six, torch.tensor([1.0, 0, 0, 0, 1, 0]).expand(2, 24, 6), rtol=0, atol=1e-6)
    assert f[:, 288:].abs().max() < 1e-6  # velocity differences


def test_observation_is_invariant_to_yaw_and_ground_translation():
    lib = _lib()
    d = lib.frames(torch.zeros(1, dtype=torch.long), torch.tensor([2]))
    nxt = lib.frames(torch.zeros(1, dtype=torch.long), torch.tensor([3]))
    obs = imitation_observation(d.body_pos, d.body_quat, d.body_lin_vel, d.body_ang_vel, [nxt])
    yaw = rot.quat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0]), torch.tensor(1.3))
    shift = torch.tensor([2.0, -1.0, 0.0])

    def move(x):
        return type(x)(**{k: getattr(x, k) for k in x.__dataclass_fields__})

    def tf(pos, quat, lin, ang):
        return (rot.quat_rotate(yaw, pos) + shift, rot.quat_mul(yaw.expand_as(quat), quat),
                rot.quat_rotate(yaw, lin), rot.quat_rotate(yaw, ang))

    n2 = move(nxt)
    n2.body_pos, n2.body_quat, n2.body_lin_vel, n2.body_ang_vel = tf(nxt.body_pos, nxt.body_quat, nxt.body_lin_vel, nxt.body_ang_vel)
    obs2 = imitation_observation(*tf(d.body_pos, d.body_quat, d.body_lin_vel, d.body_ang_vel), [n2])
    torch.testing.assert_close(obs2, obs, rtol=0, atol=2e-5)
    assert (obs[:, SELF_OBS_DIM:SELF_OBS_DIM + 72].abs() > 1e-3).any()  # the next frame differs
