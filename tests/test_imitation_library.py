"""Motion library: layout, finite-difference velocities, counter-based sampling, corpus loading."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from warp_physdiff.body import skeleton
from warp_physdiff.imitation.library import MotionLibrary, hash_uniform
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion

FPS = 30.0


def _motion(T=20, yaw_rate=0.6, knee_rate=1.2, speed=1.0, name="m"):
    """Root moving along +X at ``speed`` and turning about Z; the left knee bending about Y."""
    t = np.arange(T) / FPS
    root = np.stack([speed * t, np.zeros(T), np.full(T, 0.9)], -1)
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw_rate * t)
    knee = skeleton.SMPL_JOINT_NAMES.index("L_Knee")
    q[:, knee] = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), knee_rate * t)
    return Motion(FPS, root, q, name=name)


def test_layout_is_depth_first_and_matches_forward_kinematics():
    m = _motion()
    lib = MotionLibrary([m, _motion(T=7, name="b")])
    assert lib.num_clips == 2 and lib.num_frames == 27
    assert lib.clip_offset.tolist() == [0, 20] and lib.clip_length.tolist() == [20, 7]
    d = lib.frames(torch.tensor([0, 0]), torch.tensor([3, 50]))  # 50 clamps to the last frame
    np.testing.assert_allclose(d.body_pos[0].numpy(), m.joints[3][skeleton.DFS_TO_SMPL], atol=1e-6)
    np.testing.assert_allclose(d.body_pos[1].numpy(), m.joints[19][skeleton.DFS_TO_SMPL], atol=1e-6)
    np.testing.assert_allclose(np.abs((d.body_quat[0].numpy() * m.global_quat[3][skeleton.DFS_TO_SMPL]).sum(-1)), 1.0, atol=1e-6)
    q = d.sim_q()
    assert q.shape == (2, 99) and lib.frames(torch.tensor([1]), torch.tensor([0])).sim_qd().shape == (1, 75)
    np.testing.assert_allclose(q[0, :3].numpy(), m.root_pos[3], atol=1e-6)
    knee_dfs = int(skeleton.SMPL_TO_DFS[skeleton.SMPL_JOINT_NAMES.index("L_Knee")])
    np.testing.assert_allclose(q[0, 7 + 4 * (knee_dfs - 1): 7 + 4 * knee_dfs].numpy(), m.joint_quat[3, 4], atol=1e-6)


def test_finite_difference_velocities():
    yaw_rate, knee_rate = 0.6, 1.2
    lib = MotionLibrary([_motion(yaw_rate=yaw_rate, knee_rate=knee_rate)])
    d = lib.frames(torch.zeros(3, dtype=torch.long), torch.tensor([0, 10, 19]))
    np.testing.assert_allclose(d.body_lin_vel[:, 0].numpy(), [[1.0, 0, 0]] * 3, atol=1e-5)
    np.testing.assert_allclose(d.root_ang_vel_local.numpy(), [[0, 0, yaw_rate]] * 3, atol=1e-5)
    np.testing.assert_allclose(d.body_ang_vel[:, 0].numpy(), [[0, 0, yaw_rate]] * 3, atol=1e-5)
    knee_dfs = int(skeleton.SMPL_TO_DFS[skeleton.SMPL_JOINT_NAMES.index("L_Knee")])
    jv = d.joint_ang_vel[:, knee_dfs - 1].numpy()
    np.testing.assert_allclose(jv, [[0, knee_rate, 0]] * 3, atol=1e-5)
    assert np.abs(np.delete(d.joint_ang_vel.numpy(), knee_dfs - 1, axis=1)).max() < 1e-6
    # the shin's world angular velocity: yaw about Z plus the knee rate about the rotated Y
    shin = knee_dfs
    f = 10
    yaw = Rotation.from_rotvec([0, 0, yaw_rate * f / FPS])
    expect = np.array([0, 0, yaw_rate]) + yaw.apply([0, knee_rate, 0])
    np.testing.assert_allclose(d.body_ang_vel[1, shin].numpy(), expect, atol=2e-3)
    # a moving body's linear velocity: the central difference of its positions
    pos = lib.data.body_pos[:, shin].numpy()
    np.testing.assert_allclose(d.body_lin_vel[1, shin].numpy(), (pos[11] - pos[9]) * FPS / 2, atol=1e-5)


def test_angular_velocity_frames_for_a_constant_world_rate():
    T, omega = 12, np.array([0.7, -0.4, 1.1])
    q0 = Rotation.from_rotvec([0.3, 1.0, -0.5])
    root_rot = Rotation.from_rotvec(np.outer(np.arange(T) / FPS, omega)) * q0
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    q[:, 0] = rot.xyzw_to_wxyz(root_rot.as_quat())
    lib = MotionLibrary([Motion(FPS, np.zeros((T, 3)), q)])
    d = lib.frames(torch.zeros(T, dtype=torch.long), torch.arange(T))
    np.testing.assert_allclose(d.body_ang_vel[:, 0].numpy(), np.tile(omega, (T, 1)), atol=1e-5)
    np.testing.assert_allclose(d.root_ang_vel_local.numpy(), root_rot.inv().apply(omega), atol=1e-5)
    # every body is rigidly attached to the root here: the same world rate, no joint velocity
    np.testing.assert_allclose(d.body_ang_vel[:, 12].numpy(), np.tile(omega, (T, 1)), atol=1e-5)
    assert d.joint_ang_vel.abs().max() < 1e-6


def test_counter_based_sampling_is_deterministic_and_independent_of_batching():
    lib = MotionLibrary([_motion(T=10), _motion(T=31), _motion(T=2)])
    envs = torch.arange(4000)
    ep = torch.full((4000,), 3)
    clip, frame = lib.sample_starts(7, envs, ep)
    clip2, frame2 = lib.sample_starts(7, envs[[5, 17]], ep[[5, 17]])
    assert clip2.tolist() == clip[[5, 17]].tolist() and frame2.tolist() == frame[[5, 17]].tolist()
    assert (frame >= 0).all() and (frame < lib.clip_length[clip] - 1).all()
    # uniform over the 9 + 30 + 1 start frames
    counts = torch.bincount(clip, minlength=3).double() / 4000
    np.testing.assert_allclose(counts.numpy(), [9 / 40, 30 / 40, 1 / 40], atol=0.02)
    other, _ = lib.sample_starts(7, envs, ep + 1)
    assert (other != clip).any()
    u = hash_uniform(0, torch.arange(10), torch.zeros(10, dtype=torch.long))
    assert torch.equal(u, hash_uniform(0, torch.arange(10), torch.zeros(10, dtype=torch.long)))
    assert not torch.equal(u, hash_uniform(1, torch.arange(10), torch.zeros(10, dtype=torch.long)))


def test_from_corpus_and_bad_input(tmp_path):
    (tmp_path / "motions").mkdir()
    clips = []
    for i, split in enumerate(["train", "val", "train", "train"]):
        _motion(T=5 + i, name="").save(tmp_path / "motions" / f"c{i}.npz")
        clips.append({"id": f"c{i}", "split": split, "num_frames": 5 + i, "motion": f"motions/c{i}.npz",
                      "mirrored": i == 3})
    (tmp_path / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    lib = MotionLibrary.from_corpus(tmp_path, "train")
    assert lib.names == ["c0", "c2", "c3"] and lib.clip_length.tolist() == [5, 7, 8]
    from warp_physdiff.imitation.library import load_corpus_motions

    assert [m.name for m in load_corpus_motions(tmp_path, "train", exclude_mirrored=True)] == ["c0", "c2"]
    with pytest.raises(ValueError, match="split"):
        MotionLibrary.from_corpus(tmp_path, "dev")
    with pytest.raises(ValueError, match="at least 2 frames"):
        MotionLibrary([_motion(T=1)])
    with pytest.raises(ValueError, match="fps"):
        MotionLibrary([_motion(), Motion(60.0, np.zeros((3, 3)), rot.quat_identity((3, 24)))])


def test_motion_pack_roundtrip(tmp_path):
    from warp_physdiff.imitation.library import load_motion_pack, save_motion_pack

    ms = [_motion(T=9, name="a"), _motion(T=4, yaw_rate=-1.0, name="b")]
    path = save_motion_pack(ms, tmp_path / "pack.npz")
    back = load_motion_pack(path)
    assert [m.name for m in back] == ["a", "b"] and [m.num_frames for m in back] == [9, 4]
    for a, b in zip(ms, back):
        np.testing.assert_allclose(b.root_pos, a.root_pos, atol=1e-6)
        np.testing.assert_allclose(np.abs((b.joint_quat * a.joint_quat).sum(-1)), 1.0, atol=1e-6)
        assert np.abs(b.joint_quat - a.joint_quat).max() < 1e-3  # float16 storage
    lib = MotionLibrary.from_corpus(path)
    assert lib.names == ["a", "b"] and lib.clip_length.tolist() == [9, 4]
    with pytest.raises(ValueError, match="npz"):
        save_motion_pack(ms, tmp_path / "pack.bin")
