"""The projection's IK keeps the rotations joint positions leave free (bone twist, leaf bodies).

Without this the conversion features -> joints -> IK -> features replaced the x0's 6D rotations by
the IK's own choice of twist at every projection, and in-loop projections drifted away from the
corpus (docs/physdiff.md, "Where the FID went").
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

from warp_physdiff.body import skeleton
from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation.projector import ProjectionResult
from warp_physdiff.motion import humanml3d, ik
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion, forward_kinematics
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler, features_to_ik_motions

from conftest import REPO

pytestmark = pytest.mark.usefixtures("one_torch_thread")

J22 = skeleton.HUMANML3D_NUM_JOINTS
_N = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}


def _angle(a, b):
    """Rotation angle [rad] between w-x-y-z quaternions (..., 4)."""
    d = np.abs((np.asarray(a) * np.asarray(b)).sum(-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def _twisted_motion(T: int = 24, fps: float = 20.0, seed: int = 0) -> Motion:
    """A smooth motion with sizeable twist about the bones, standing on the ground, hands at rest."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / fps
    phase = rng.uniform(0, 2 * np.pi, (1, 24, 3))
    amp = rng.uniform(0.1, 0.5, (1, 24, 3))
    rv = amp * np.sin(2 * np.pi * 0.7 * t[:, None, None] + phase)
    q = rot.quat_from_rotvec(rv)
    q[:, 22:] = [1.0, 0.0, 0.0, 0.0]
    q[:, 0] = rot.quat_from_rotvec(np.stack([0.05 * np.sin(t), 0.05 * np.cos(t), 0.4 * t], -1))
    root = np.stack([0.8 * t, 0.1 * np.sin(t), np.full(T, 0.95)], -1)
    return Motion(fps, root, q, default_body().offsets)


def test_prior_rotations_are_recovered_exactly_from_their_joints():
    m = _twisted_motion()
    root, q = ik.ik_from_joints(m.joints[:, :J22], m.offsets, prior_quat=m.joint_quat)
    assert np.abs(root - m.root_pos).max() < 1e-9
    assert _angle(q[:, :J22], m.joint_quat[:, :J22]).max() < 1e-6
    # the heuristics cannot know the twist: several degrees off somewhere
    _, qh = ik.ik_from_joints(m.joints[:, :J22], m.offsets)
    assert _angle(qh[:, 1:J22], m.joint_quat[:, 1:J22]).max() > np.deg2rad(5.0)
    # 22 prior rows (as the features carry) give the same; torch input too
    _, q22 = ik.ik_from_joints(m.joints[:, :J22], m.offsets, prior_quat=m.joint_quat[:, :J22])
    np.testing.assert_allclose(q22, q, atol=1e-12)


def test_prior_twist_is_kept_and_bones_follow_the_targets():
    m = _twisted_motion(seed=1)
    rng = np.random.default_rng(2)
    target = m.joints[:, :J22] + rng.normal(scale=0.02, size=(m.num_frames, J22, 3))
    root, q = ik.ik_from_joints(target, m.offsets, prior_quat=m.joint_quat)
    solved = forward_kinematics(root, q, m.offsets)[0]
    _, g_solved = forward_kinematics(root, q, m.offsets)
    for body, child in (("L_Shoulder", "L_Elbow"), ("R_Elbow", "R_Wrist"), ("L_Hip", "L_Knee"), ("R_Knee", "R_Ankle")):
        b, c = _N[body], _N[child]
        # the bone points from the solved joint at the child's target
        aim = target[:, c] - solved[:, b]
        bone = solved[:, c] - solved[:, b]
        cos = (aim * bone).sum(-1) / np.linalg.norm(aim, axis=-1) / np.linalg.norm(bone, axis=-1)
        assert cos.min() > 1 - 1e-9, body
        # against the prior's local rotation on the solved parent the body only swings: no twist
        # about its bone
        g0 = rot.quat_mul(g_solved[:, skeleton.SMPL_PARENTS[b]], m.joint_quat[:, b])
        rel = rot.quat_mul(rot.quat_conj(g0), g_solved[:, b])
        axis = m.offsets[c] / np.linalg.norm(m.offsets[c])
        twist = 2 * np.arctan2((rel[:, 1:] * axis).sum(-1), rel[:, 0])
        assert np.abs((twist + np.pi) % (2 * np.pi) - np.pi).max() < 1e-6, body
    # leaves keep the prior's local rotation
    for leaf in ("Head", "L_Wrist", "R_Foot"):
        assert _angle(q[:, _N[leaf]], m.joint_quat[:, _N[leaf]]).max() < 1e-6


def test_bad_prior_raises():
    j = np.zeros((2, 5, J22, 3))
    with pytest.raises(ValueError, match="prior_quat: expected shape"):
        ik.ik_from_joints(j, prior_quat=np.zeros((2, 4, J22, 4)))
    with pytest.raises(ValueError, match="prior_quat: expected shape"):
        ik.ik_from_joints(j, prior_quat=np.zeros((2, 5, 21, 4)))
    bad = np.tile([1.0, 0, 0, 0], (2, 5, J22, 1))
    bad[0, 1, 3, 2] = np.nan
    with pytest.raises(ValueError, match="prior_quat: non-finite"):
        ik.ik_from_joints(j, prior_quat=bad)


def test_feature_rotations_are_the_motions_local_rotations():
    m = _twisted_motion()
    feats, _ = humanml3d.motion_to_features(m)
    r = humanml3d.feature_rotations(feats)
    assert r.shape == (len(feats), J22, 4)
    assert _angle(r[:, 1:], m.joint_quat[:-1, 1:J22]).max() < 1e-6
    assert _angle(r[:, 0], np.array([1.0, 0, 0, 0])).max() == 0.0
    with pytest.raises(ValueError, match=r"data: expected shape \(T, 263\)"):
        humanml3d.feature_rotations(feats[None])


def test_conversion_chain_is_the_identity_on_consistent_features():
    m = _twisted_motion(T=30)
    feats, _ = humanml3d.motion_to_features(m)
    body = default_body()
    for keep in (True, False):
        back = features_to_ik_motions([feats], 20.0, body.offsets, 0.0, extend=1, keep_rotations=keep)[0]
        f2, _ = humanml3d.motion_to_features(back)
        d6 = np.abs(f2[:, humanml3d.FEATURE_SLICES["rot6d"]] - feats[:, humanml3d.FEATURE_SLICES["rot6d"]]).max()
        # positions and velocities: exact, the last row too (its velocities give the frame after it)
        for g in ("root_rot_vel", "root_lin_vel", "root_height", "ric", "local_vel", "foot_contact"):
            sl = humanml3d.FEATURE_SLICES[g]
            assert np.abs(f2[:, sl] - feats[:, sl]).max() < 1e-6, g
        if keep:
            assert d6 < 1e-5
        else:
            assert d6 > 0.05  # the heuristic twist is not the motion's


class _Identity:
    """A projector that returns its input motions (the conversion chain alone)."""

    def __init__(self):
        self.body = default_body()

    def project_with_info(self, motions):
        n = len(motions)
        return ProjectionResult(list(motions), np.ones(n, bool), [[] for _ in range(n)], np.zeros(n))


def _untrained_generator():
    spec = importlib.util.spec_from_file_location("physdiff_demo_rot", REPO / "examples" / "demo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["physdiff_demo_rot"] = mod
    spec.loader.exec_module(mod)
    return mod.untrained_generator()


def test_sampler_projection_keeps_the_x0_rotations_by_default():
    assert PhysDiffConfig().keep_rotations
    gen = _untrained_generator()
    feats, _ = humanml3d.motion_to_features(_twisted_motion(T=25))
    sl = humanml3d.FEATURE_SLICES["rot6d"]
    out = {}
    for keep in (True, False):
        s = PhysDiffSampler(gen, _Identity(), PhysDiffConfig(progress=False, keep_rotations=keep))
        _, new, ok, _ = s.project_features([feats.astype(np.float32)])
        assert ok.all() and new[0].shape == feats.shape
        out[keep] = np.abs(new[0][:, sl] - feats[:, sl]).max()
    assert out[True] < 1e-4 < 0.05 < out[False]


def test_projector_residual_flag_reaches_the_rollout(monkeypatch):
    import warp_physdiff.imitation.projector as projector_mod
    from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig

    seen = []

    class Spy(projector_mod.TrackingLoop):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            seen.append(self.residual)

    monkeypatch.setattr(projector_mod, "TrackingLoop", Spy)
    m = _twisted_motion(T=6, fps=30.0)
    for residual in (True, False):
        PhysicsProjector(None, config=ProjectorConfig(residual=residual)).project([m])
    assert seen == [True, False]


def test_projector_down_force_limit_reaches_the_tracking_env(monkeypatch):
    """``ProjectorConfig.wrench_down_force_limit`` overrides the policy's trained bound of the
    downward residual force in the env the projection runs; None keeps the trained one."""
    import warp_physdiff.imitation.projector as projector_mod
    from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig

    limits = []

    class Spy(projector_mod.TrackingLoop):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            limits.append((self.env.config.wrench_down_force_limit, float(self.env._wrench_limit_neg[2]),
                           float(self.env._wrench_limit[2])))

    monkeypatch.setattr(projector_mod, "TrackingLoop", Spy)
    m = _twisted_motion(T=6, fps=30.0)
    PhysicsProjector(None, config=ProjectorConfig(wrench_down_force_limit=0.0)).project([m])
    PhysicsProjector(None).project([m])
    assert limits == [(0.0, 0.0, 300.0), (None, 300.0, 300.0)]
    for bad in (-5.0, "0", True):
        with pytest.raises(ValueError, match="ProjectorConfig.wrench_down_force_limit"):
            ProjectorConfig(wrench_down_force_limit=bad)


def test_conversion_chain_recomputes_the_first_yaw_rate_from_the_first_frames_joints():
    """Features whose first frame's joints face away from their heading (as the denoiser's do, by
    about 0.02 rad: benchmarks/RESULTS.md, "Which feature groups carry the FID change of one
    projection") come back from features -> IK -> features with the first frame's yaw rate
    changed: the recomputed features follow the joints, not the generated yaw rate."""
    m = _twisted_motion(T=30)
    feats, _ = humanml3d.motion_to_features(m)
    ric = humanml3d.FEATURE_SLICES["ric"]
    col = humanml3d.FEATURE_SLICES["root_rot_vel"].start
    bad = feats.copy()
    delta = 0.03  # the first frame's joints turned by 0.03 rad about the vertical through the root
    p = bad[0, ric].reshape(-1, 3).copy()
    c, s = np.cos(delta), np.sin(delta)
    bad[0, ric] = np.stack([c * p[:, 0] + s * p[:, 2], p[:, 1], -s * p[:, 0] + c * p[:, 2]], -1).reshape(-1)
    back = features_to_ik_motions([bad], 20.0, default_body().offsets, 0.0, extend=1, keep_rotations=True)[0]
    f2, _ = humanml3d.motion_to_features(back)
    # the first row's yaw rate follows the turned joints (part of the turn: the second frame's
    # facing is smoothed over 20 frames, frame 0 among them); the later rows barely change
    assert 0.2 * delta < abs(f2[0, col] - bad[0, col]) < delta
    assert np.abs(f2[1:, col] - bad[1:, col]).max() < 0.05 * delta
