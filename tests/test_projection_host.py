"""The batched host-side paths of a PhysDiff projection against their motion-by-motion forms:
sign continuity, resampling, the reference library, features -> IK motions, motions ->
features, and the projector's kept (eager) loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from warp_physdiff.body import skeleton
from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation import library as library_mod
from warp_physdiff.imitation.library import MotionLibrary
from warp_physdiff.imitation.projector import PhysicsProjector
from warp_physdiff.motion import humanml3d
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion, forward_kinematics
from warp_physdiff.motion.ops import resample, resample_batch
from warp_physdiff.physdiff import (DEFAULT_SOLE_OFFSET, _features_to_ik_motions_each, features_to_ik_motions,
                                    motions_to_features)


def _stride(k: int, T: int, fps: float = 20.0) -> Motion:
    """A walking stride of T frames at ``fps``, variant ``k`` (frequency, turn, arm swing)."""
    t = np.arange(T) / fps
    f = 1.0 + 0.1 * k
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    y, x = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    swing = 0.35 * np.sin(2 * np.pi * f * t)
    q[:, 1] = rot.quat_from_axis_angle(y, -swing)
    q[:, 2] = rot.quat_from_axis_angle(y, swing)
    q[:, 4] = rot.quat_from_axis_angle(y, 0.3 + 0.3 * np.sin(2 * np.pi * f * t + 1.0))
    q[:, 16] = rot.quat_from_axis_angle(x, -1.2 + 0.2 * swing)
    q[:, 17] = rot.quat_from_axis_angle(x, 1.2 + 0.2 * swing)
    yaw = 0.3 * (k - 1.5) * t
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    q[1::3] *= -1.0  # sign flips for the continuity passes to undo
    root = np.stack([np.cumsum(np.cos(yaw)) * 0.05, np.cumsum(np.sin(yaw)) * 0.05, 0.93 + 0.02 * swing], -1)
    return Motion(fps, root, q, name=f"stride_{k}")


def _features(lengths, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k, n in enumerate(lengths):
        f = humanml3d.motion_to_features(_stride(k % 4, n + 1))[0]
        out.append(f + 0.005 * rng.standard_normal(f.shape))
    return out


def _quat_continuous_loop(q, axis=0):
    """The frame-by-frame definition of rot.quat_continuous."""
    q = np.moveaxis(np.array(q, copy=True), axis, 0)
    for t in range(1, q.shape[0]):
        flip = (q[t] * q[t - 1]).sum(-1, keepdims=True) < 0
        q[t] = np.where(flip, -q[t], q[t])
    return np.moveaxis(q, 0, axis)


@pytest.mark.parametrize("shape, axis", [((50, 4), 0), ((40, 3, 5, 4), 0), ((6, 40, 24, 4), 1), ((1, 4), 0),
                                         ((2, 24, 4), 0)])
def test_quat_continuous_matches_the_frame_by_frame_rule(shape, axis):
    q = np.random.default_rng(1).standard_normal(shape)
    if shape[axis] > 20:  # dots of exactly 0 (the rule then keeps the sign) and a NaN frame
        for t, v in ((5, [1, 0, 0, 0.0]), (6, [0, 1, 0, 0.0]), (7, [-1, 0, 0, 0.0]), (20, [np.nan] * 4)):
            idx = [slice(None)] * len(shape)
            idx[axis] = t
            q[tuple(idx)] = v
    assert np.array_equal(rot.quat_continuous(q, axis), _quat_continuous_loop(q, axis), equal_nan=True)


def test_resample_batch_equals_resample_motion_by_motion():
    ms = [_stride(0, 27), _stride(1, 27), _stride(2, 19), _stride(3, 12, fps=30.0), _stride(1, 1)]
    for fps, nf in ((30.0, None), (20.0, [30, 28, 20, 9, 2]), ([30.0, 20.0, 30.0, 20.0, 30.0], None)):
        got = resample_batch(ms, fps, nf)
        fl = fps if isinstance(fps, list) else [fps] * len(ms)
        nl = nf if isinstance(nf, list) else [nf] * len(ms)
        for g, m, f, n in zip(got, ms, fl, nl):
            ref = resample(m, f, n)
            assert g.fps == ref.fps and g.name == ref.name
            assert np.array_equal(g.root_pos, ref.root_pos) and np.array_equal(g.joint_quat, ref.joint_quat)
    with pytest.raises(ValueError, match="fps, num_frames: expected one value or 5"):
        resample_batch(ms, [30.0, 20.0])
    with pytest.raises(ValueError, match=r"fps\[0\]: expected a positive number"):
        resample_batch(ms, -1.0)


def _library_reference(motions, offsets):
    """MotionLibrary's reference fields computed clip by clip (its former construction)."""
    order = skeleton.DFS_TO_SMPL
    cols = {}
    for m in motions:
        fps = m.fps
        local = _quat_continuous_loop(m.joint_quat)
        pos, glob = forward_kinematics(m.root_pos, local, offsets)
        glob = _quat_continuous_loop(glob)
        local, pos, glob = local[:, order], pos[:, order], glob[:, order]
        vals = {"root_pos": m.root_pos, "root_quat": local[:, 0], "local_quat": local, "body_pos": pos,
                "body_quat": glob, "body_lin_vel": library_mod._central(pos, fps),
                "body_ang_vel": library_mod._rot_rate(glob, fps, world=True),
                "root_ang_vel_local": library_mod._rot_rate(local[:, 0], fps, world=False),
                "joint_ang_vel": library_mod._rot_rate(local[:, 1:], fps, world=False)}
        for k, v in vals.items():
            cols.setdefault(k, []).append(v)
    return {k: torch.as_tensor(np.concatenate(v), dtype=torch.float32) for k, v in cols.items()}


def test_library_of_mixed_lengths_equals_the_clip_by_clip_build_and_refills_in_place():
    offsets = default_body().offsets
    ms = [_stride(k % 4, n, fps=30.0) for k, n in enumerate([14, 9, 14, 2, 9, 14])]
    lib = MotionLibrary(ms, offsets=offsets)
    ref = _library_reference(ms, offsets)
    for k, v in ref.items():
        assert torch.equal(getattr(lib.data, k), v), k
    assert lib.clip_length.tolist() == [14, 9, 14, 2, 9, 14]
    # refill: other motions of the same lengths, written into the same tensors
    other = [_stride((k + 1) % 4, m.num_frames, fps=30.0) for k, m in enumerate(ms)]
    ptr = lib.data.body_pos.data_ptr()
    lib.refill(other)
    fresh = MotionLibrary(other, offsets=offsets)
    assert lib.data.body_pos.data_ptr() == ptr
    for k in ref:
        assert torch.equal(getattr(lib.data, k), getattr(fresh.data, k)), k
    with pytest.raises(ValueError, match="expected 6 motions of lengths"):
        lib.refill(other[:2])
    with pytest.raises(ValueError, match=r"motions\[0\]: expected 30.0 fps"):
        lib.refill([resample(other[0], 20.0, 14)] + other[1:])


@pytest.mark.parametrize("keep, extend", [(True, 1), (False, 0), (True, 2)])
def test_features_to_ik_motions_batched_equals_sample_by_sample(keep, extend):
    offsets = default_body().offsets
    feats = _features([20, 14, 20, 20, 3])
    inputs = [torch.as_tensor(f, dtype=torch.float32) if i % 2 else f for i, f in enumerate(feats)]
    got = features_to_ik_motions(inputs, 20.0, offsets, extend=extend, keep_rotations=keep)
    as_np = [f.double().numpy() if isinstance(f, torch.Tensor) else f for f in inputs]
    ref = _features_to_ik_motions_each(as_np, 20.0, offsets, DEFAULT_SOLE_OFFSET, None, extend, keep)
    assert [m.num_frames for m in got] == [n + extend for n in (20, 14, 20, 20, 3)]
    for g, r in zip(got, ref):
        assert np.array_equal(g.root_pos, r.root_pos) and np.array_equal(g.joint_quat, r.joint_quat)
    bad = [feats[0], feats[1].copy()]
    bad[1][4, 7] = np.nan
    with pytest.raises(ValueError, match="non-finite value"):
        features_to_ik_motions(bad, 20.0, offsets)
    with pytest.raises(ValueError, match=r"features\[1\]: expected shape \(L, 263\)"):
        features_to_ik_motions([feats[0], feats[1][:, :10]], 20.0, offsets)


def test_joints_to_features_batch_equals_clip_by_clip():
    ms = [_stride(k, 25) for k in range(4)]
    joints = np.stack([m.joints for m in ms])
    quat = np.stack([m.joint_quat for m in ms])
    got = humanml3d.joints_to_features_batch(joints, quat)
    for k, m in enumerate(ms):
        assert np.array_equal(got[k], humanml3d.joints_to_features(m.joints, m.joint_quat)[0])
    with pytest.raises(ValueError, match=r"joints: expected shape \(n, T, 22 or 24, 3\)"):
        humanml3d.joints_to_features_batch(joints[0], quat[0])


def test_motions_to_features_batched_equals_motion_by_motion():
    ms = [_stride(0, 30, fps=30.0), _stride(1, 30, fps=30.0), _stride(2, 21, fps=20.0), _stride(3, 13, fps=30.0)]
    rows = [20, 25, 20, 9]  # the second is short of its rows (padded with its last row)
    got = motions_to_features(ms, rows)
    for g, m, n in zip(got, ms, rows):
        f, _ = humanml3d.motion_to_features(m)
        if len(f) < n:
            f = np.concatenate([f, np.repeat(f[-1:], n - len(f), 0)], 0)
        assert g.dtype == np.float32 and np.array_equal(g, f[:n].astype(np.float32))


def test_projector_keeps_its_eager_loop_and_restarts_it_like_a_new_one():
    kin = features_to_ik_motions(_features([12, 12, 8]), 20.0, default_body().offsets, extend=1)
    other = features_to_ik_motions(_features([12, 12, 8], seed=1), 20.0, default_body().offsets, extend=1)
    proj = PhysicsProjector(None)
    proj.project_with_info(kin)
    loop = proj._loop
    assert loop is not None and loop.graphs is None
    again = proj.project_with_info(other)
    assert proj._loop is loop  # same lengths: the env and the buffers are reused
    fresh = PhysicsProjector(None).project_with_info(other)
    for a, b in zip(again.motions, fresh.motions):
        assert np.array_equal(a.root_pos, b.root_pos) and np.array_equal(a.joint_quat, b.joint_quat)
    assert again.failed_frames == fresh.failed_frames and np.array_equal(again.joint_error, fresh.joint_error)
    proj.project_with_info(other[:2])  # other lengths: a new loop
    assert proj._loop is not loop


def test_project_x0_equals_the_sample_by_sample_hook():
    # mixed lengths in one x0 (B, T, 263): each sample's valid rows replaced, the padding kept
    from conftest import REPO
    import importlib.util
    import sys

    from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler

    spec = importlib.util.spec_from_file_location("physdiff_demo_host", REPO / "examples" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    sys.modules["physdiff_demo_host"] = demo
    spec.loader.exec_module(demo)
    s = PhysDiffSampler(demo.untrained_generator(), PhysicsProjector(None), PhysDiffConfig(progress=False))
    frames = [12, 8, 12]
    x0 = torch.zeros(3, 14, 263)
    for b, f in enumerate(_features(frames)):
        x0[b, :frames[b]] = torch.as_tensor(f, dtype=torch.float32)
    x0[:, 12:] = 7.0  # padding rows
    out, motions, new, ok, failed = s.project_x0(x0, frames)
    ref_m, ref_new, ref_ok, ref_failed = s.project_features([x0[b, :frames[b]] for b in range(3)])
    ref = x0.clone()
    for b in range(3):
        ref[b, :frames[b]] = torch.as_tensor(ref_new[b], dtype=x0.dtype)
    assert torch.equal(out, ref) and out.dtype == x0.dtype
    assert all(np.array_equal(a, b) for a, b in zip(new, ref_new))
    assert np.array_equal(ok, ref_ok) and failed == ref_failed
    assert [m.num_frames for m in motions] == frames


def test_the_batched_paths_in_small_chunks_give_the_same(monkeypatch):
    # large batches are cut into chunks of about N frames; chunks of 1-2 clips give the same
    from warp_physdiff import physdiff
    from warp_physdiff.motion import ops

    for mod, name in ((physdiff, "_CHUNK_FRAMES"), (physdiff, "_CHUNK_FRAMES_IK"), (ops, "_CHUNK_FRAMES"),
                      (library_mod, "_CHUNK_FRAMES")):
        monkeypatch.setattr(mod, name, 30)
    test_resample_batch_equals_resample_motion_by_motion()
    test_library_of_mixed_lengths_equals_the_clip_by_clip_build_and_refills_in_place()
    test_features_to_ik_motions_batched_equals_sample_by_sample(True, 1)
    test_motions_to_features_batched_equals_motion_by_motion()


def _torch_library_matches(ms, offsets, device):
    lengths = np.array([m.num_frames for m in ms])
    ref = library_mod._reference_arrays(ms, lengths, 30.0, offsets)
    got = library_mod._reference_tensors(ms, lengths, 30.0, offsets, torch.device(device))
    for k, v in ref.items():
        g = got[k].cpu().numpy()
        assert g.dtype == np.float32 and g.shape == v.shape, k
        # float32 results of the same float64 arithmetic (the device's transcendental functions
        # may differ in the last float64 bits)
        np.testing.assert_allclose(g, v.astype(np.float32), rtol=1e-6, atol=1e-6, err_msg=k)


def test_the_device_library_build_matches_the_numpy_one_on_cpu():
    # the CUDA library build (torch on the device) run by torch on the CPU
    ms = [_stride(k % 4, n, fps=30.0) for k, n in enumerate([14, 9, 14, 2, 9, 1 + 13])]
    _torch_library_matches(ms, default_body().offsets, "cpu")
    q = np.random.default_rng(2).standard_normal((30, 5, 4))
    q[7, 1], q[8, 1], q[9, 1], q[12, 2] = [1, 0, 0, 0.0], [0, 1, 0, 0.0], [-1, 0, 0, 0.0], [np.nan] * 4
    assert np.array_equal(library_mod._quat_continuous_torch(torch.as_tensor(q)).numpy(), _quat_continuous_loop(q),
                          equal_nan=True)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_cuda_library_build_matches_the_numpy_one():
    offsets = default_body().offsets
    ms = [_stride(k % 4, n, fps=30.0) for k, n in enumerate([14, 9, 14, 2, 9, 14])]
    _torch_library_matches(ms, offsets, "cuda")
    lib = MotionLibrary(ms, device="cuda", offsets=offsets)
    other = [_stride((k + 1) % 4, m.num_frames, fps=30.0) for k, m in enumerate(ms)]
    lib.refill(other)
    fresh = MotionLibrary(other, device="cuda", offsets=offsets)
    for k in library_mod._reference_arrays(ms, np.array([m.num_frames for m in ms]), 30.0, offsets):
        assert torch.equal(getattr(lib.data, k), getattr(fresh.data, k)), k
