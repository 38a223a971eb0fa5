"""Resampling, mirroring, looping and placing motions (warp_physdiff.motion.ops)."""

import numpy as np
import pytest

from warp_physdiff.body import skeleton
from warp_physdiff.motion import ops
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion


def _random_motion(T=31, fps=30.0, seed=0):
    rng = np.random.default_rng(seed)
    rv = np.cumsum(rng.normal(scale=0.05, size=(T, 24, 3)), 0)
    root = np.cumsum(rng.normal(scale=0.01, size=(T, 3)), 0) + [0, 0, 0.9]
    return Motion(fps, root, rot.quat_from_rotvec(rv))


def test_resample_30_20_30_exact_on_shared_instants():
    m = _random_motion(T=31)
    m20 = ops.resample(m, 20.0)
    assert m20.num_frames == 21 and m20.fps == 20.0
    # every second 20 fps frame falls on every third 30 fps frame
    np.testing.assert_array_equal(m20.joint_quat[::2], m.joint_quat[::3])
    np.testing.assert_array_equal(m20.root_pos[::2], m.root_pos[::3])
    back = ops.resample(m20, 30.0)
    assert back.num_frames == 31
    np.testing.assert_array_equal(back.joint_quat[::3], m.joint_quat[::3])
    np.testing.assert_array_equal(back.root_pos[::3], m.root_pos[::3])


def test_resample_slerps_between_frames():
    # constant angular velocity about Z: resampling must land on the same curve
    T = 11
    ang = np.linspace(0, 1.0, T)
    q = np.zeros((T, 24, 4))
    q[..., 0] = 1
    q[:, 3] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), ang)
    root = np.stack([ang, 0 * ang, 0 * ang], -1)
    m = Motion(10.0, root, q)
    m2 = ops.resample(m, 25.0)
    t = np.arange(m2.num_frames) / 25.0
    np.testing.assert_allclose(rot.quat_angle(m2.joint_quat[:, 3]), t, atol=1e-12)
    np.testing.assert_allclose(m2.root_pos[:, 0], t, atol=1e-12)


def test_resample_times_uneven_and_validation():
    times = np.array([0.0, 0.1, 0.3])
    pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    q = rot.quat_identity((3, 2))
    p, qq = ops.resample_times(times, pos, q, np.array([0.0, 0.05, 0.1, 0.2, 0.3]))
    np.testing.assert_allclose(p[:, 0], [0, 0.5, 1, 2, 3])
    with pytest.raises(ValueError, match="times"):
        ops.resample_times(np.array([0.0, 0.0, 0.1]), pos, q, np.array([0.0]))
    with pytest.raises(ValueError, match="fps"):
        ops.resample(_random_motion(), 0.0)


def test_mirror_reflects_and_swaps_exactly():
    m = _random_motion()
    mm = ops.mirror(m)
    expected = skeleton.mirror_vectors(m.joints[:, skeleton.MIRROR_SMPL])
    np.testing.assert_array_equal(mm.joints, expected)
    twice = ops.mirror(mm)
    np.testing.assert_array_equal(twice.joint_quat, m.joint_quat)
    np.testing.assert_array_equal(twice.root_pos, m.root_pos)
    np.testing.assert_array_equal(mm.offsets, m.offsets)  # the default skeleton is symmetric


def test_mirror_turns_left_hand_raise_into_right():
    q = rot.quat_identity((1, 24))
    # raise the left arm: rotate L_Shoulder about -X (its arm along +Y goes up to +Z)
    q[0, skeleton.SMPL_JOINT_NAMES.index("L_Shoulder")] = rot.quat_from_axis_angle(np.array([1.0, 0, 0]), np.pi / 2)
    m = Motion(30.0, np.zeros((1, 3)), q)
    lw, rw = skeleton.SMPL_JOINT_NAMES.index("L_Wrist"), skeleton.SMPL_JOINT_NAMES.index("R_Wrist")
    assert m.joints[0, lw, 2] > 0.3 and abs(m.joints[0, rw, 2] - m.joints[0, 0, 2]) < 0.5
    mm = ops.mirror(m)
    assert mm.joints[0, rw, 2] > 0.3 and mm.joints[0, rw, 1] < 0


def test_loop_to_duration_continues_the_cycle():
    # a straight walk-like cycle: root moves +1 m in X over one cycle, pose returns to the start
    T = 31
    t = np.linspace(0, 1, T)
    q = rot.quat_identity((T, 24))
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0, 1]), 0.3 * t)  # turns 0.3 rad per cycle
    q[:, 4] = rot.quat_from_axis_angle(np.array([0.0, 1, 0]), 0.5 * np.sin(2 * np.pi * t))
    root = np.stack([t, 0 * t, 0.9 + 0.02 * np.sin(2 * np.pi * t)], -1)
    m = Motion(30.0, root, q)
    long = ops.loop_to_duration(m, 2.5)
    assert long.duration >= 2.5
    assert long.num_frames == 1 + 3 * (T - 1)
    # continuous: no jump in the root at the seams
    step = np.linalg.norm(np.diff(long.root_pos, axis=0), axis=-1)
    assert step.max() < 2 * np.linalg.norm(np.diff(root, axis=0), axis=-1).max()
    # heading keeps increasing by 0.3 rad per cycle
    yaw = np.unwrap(rot.quat_yaw(long.joint_quat[:, 0]))
    np.testing.assert_allclose(yaw[T - 1 :: T - 1], [0.3, 0.6, 0.9], atol=1e-9)
    # local joint rotations repeat
    np.testing.assert_allclose(long.joint_quat[T:2 * T - 1, 1:], m.joint_quat[1:, 1:])


def test_normalize_heading_and_ground():
    m = _random_motion()
    q = m.joint_quat.copy()
    q[:, 0] = rot.quat_mul(rot.quat_from_axis_angle(np.array([0.0, 0, 1]), 2.0), q[:, 0])
    m = Motion(30.0, m.root_pos + [3.0, -2.0, 0.5], q)
    n = ops.normalize_heading(m)
    assert abs(rot.quat_yaw(n.joint_quat[0, 0])) < 1e-9
    np.testing.assert_allclose(n.root_pos[0, :2], 0, atol=1e-12)
    # distances are unchanged
    np.testing.assert_allclose(np.linalg.norm(np.diff(n.joints, axis=0), axis=-1),
                               np.linalg.norm(np.diff(m.joints, axis=0), axis=-1), atol=1e-9)
    g = ops.place_on_ground(n, percentile=0.0)
    assert abs(g.joints[..., 2].min()) < 1e-12


def test_motion_rejects_nan_naming_array_and_frame():
    m = _random_motion()
    root = m.root_pos.copy()
    root[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"root_pos.*frame 7"):
        Motion(30.0, root, m.joint_quat)
