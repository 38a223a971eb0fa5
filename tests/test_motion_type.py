"""The Motion type: forward kinematics and npz round trip."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation as R

from warp_physdiff.body import skeleton as sk
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion, forward_kinematics, load_motions, save_motions


def _random_motion(T=5, seed=0):
    rng = np.random.default_rng(seed)
    q = rot.quat_normalize(rng.normal(size=(T, 24, 4)))
    return Motion(30.0, rng.normal(size=(T, 3)), q, name="rand", meta={"content": "walk"})


def test_fk_against_scipy():
    m = _random_motion()
    glob = [None] * 24
    pos = np.zeros((m.num_frames, 24, 3))
    for j, p in enumerate(sk.SMPL_PARENTS):
        r = R.from_quat(rot.wxyz_to_xyzw(m.joint_quat[:, j]))
        if p < 0:
            glob[j], pos[:, j] = r, m.root_pos
        else:
            glob[j] = glob[p] * r
            pos[:, j] = pos[:, p] + glob[p].apply(np.array(sk.REST_OFFSETS[j]))
    np.testing.assert_allclose(m.joints, pos, atol=1e-12)
    jt, _ = forward_kinematics(torch.as_tensor(m.root_pos), torch.as_tensor(m.joint_quat))
    np.testing.assert_allclose(jt.numpy(), pos, atol=1e-12)


def test_rest_pose_joints():
    T = 2
    m = Motion(20.0, np.zeros((T, 3)), rot.quat_identity((T, 24)))
    np.testing.assert_allclose(m.joints[0], sk.rest_joint_positions(), atol=1e-12)


def test_npz_round_trip(tmp_path):
    m = _random_motion()
    path = m.save(tmp_path / "m.npz")
    back = Motion.load(path)
    np.testing.assert_allclose(back.joints, m.joints, atol=1e-5)
    assert back.name == "rand" and back.meta == {"content": "walk"}
    save_motions([m, _random_motion(seed=1)], tmp_path / "batch.npz")
    both = load_motions(tmp_path / "batch.npz")
    assert len(both) == 2
    with np.load(tmp_path / "batch.npz") as z:
        assert z["joints"].shape == (2, 5, 24, 3)


def test_bad_input_names_array_and_frame():
    m = _random_motion()
    root = m.root_pos.copy()
    root[3, 1] = np.nan
    with pytest.raises(ValueError, match="root_pos.*frame 3"):
        Motion(30.0, root, m.joint_quat)
    with pytest.raises(ValueError, match="joint_quat: expected shape"):
        Motion(30.0, m.root_pos, m.joint_quat[:, :22])
    with pytest.raises(ValueError, match="fps"):
        Motion(0.0, m.root_pos, m.joint_quat)
    with pytest.raises(ValueError, match="npz"):
        m.save("x.txt")
