"""Retargeting Bandai-Namco BVH and DeepMimic clips onto SMPL (warp_physdiff.motion.retarget).

Error bounds: measured on the fixtures (see docs/motion.md), with margin.
"""

import numpy as np
import pytest

from warp_physdiff.body import skeleton
from warp_physdiff.motion import bvh, deepmimic as dm, retarget as rt
from warp_physdiff.motion import rotations as rot

LEGS = ["L_Hip", "R_Hip", "L_Knee", "R_Knee", "L_Ankle", "R_Ankle"]


@pytest.fixture(scope="module")
def bandai(request):
    from conftest import TEST_DATA

    b = bvh.read_bvh(TEST_DATA / "bandai-namco" / "dataset-2_walk_normal_001_cut.bvh")
    pos, R = b.world_joints(0.01, "y")
    return b, pos, R


def _check_placed(motion):
    assert abs(rot.quat_yaw(motion.joint_quat[0, 0])) < 1e-9
    np.testing.assert_allclose(motion.root_pos[0, :2], 0.0, atol=1e-9)
    low = rt.lowest_point(motion)
    assert abs(np.percentile(low, 10.0)) < 1e-9
    assert low.min() > -0.03


def test_bandai_retarget(bandai):
    b, pos, R = bandai
    res = rt.retarget(pos, R, b.names, b.fps, rt.BANDAI_MAP)
    m = res.motion
    assert m.num_frames == 45 and m.fps == pytest.approx(30.0, rel=1e-5)
    err = dict(zip(res.mapped, res.joint_error.mean(0)))
    # measured: legs 6-12 mm, toes 23 mm, upper body 120-200 mm (SMPL's torso is longer)
    assert max(err[j] for j in LEGS) < 0.02
    assert max(err["L_Foot"], err["R_Foot"]) < 0.035
    assert res.joint_error.mean() < 0.11
    assert 0.9 < res.scale < 1.05
    _check_placed(m)
    # walking forward along +X after heading normalisation
    assert m.root_pos[-1, 0] > 0.3 and abs(m.root_pos[-1, 1]) < 0.2


def test_bandai_bone_directions_follow_the_source(bandai):
    """The upper body keeps the source's bone directions (within a few degrees)."""
    b, pos, R = bandai
    res = rt.retarget(pos, R, b.names, b.fps, rt.BANDAI_MAP)
    # compare before heading normalisation: directions relative to the pelvis frame are invariant,
    # so compare forearm direction relative to the upper-arm direction (elbow angle)
    n = {k: i for i, k in enumerate(b.names)}
    J = res.motion.joints
    S = {k: i for i, k in enumerate(skeleton.SMPL_JOINT_NAMES)}
    for side in "LR":
        a = pos[:, n[f"LowerArm_{side}"]] - pos[:, n[f"UpperArm_{side}"]]
        c = pos[:, n[f"Hand_{side}"]] - pos[:, n[f"LowerArm_{side}"]]
        src = np.arccos(np.clip((a * c).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(c, axis=-1), -1, 1))
        a = J[:, S[f"{side}_Elbow"]] - J[:, S[f"{side}_Shoulder"]]
        c = J[:, S[f"{side}_Wrist"]] - J[:, S[f"{side}_Elbow"]]
        out = np.arccos(np.clip((a * c).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(c, axis=-1), -1, 1))
        assert np.abs(np.degrees(src - out)).max() < 3.0


def test_missing_mapped_joints_are_named(bandai):
    b, pos, R = bandai
    names = list(b.names)
    names[names.index("LowerLeg_L")] = "Knee_L"
    names[names.index("Head")] = "Skull"
    with pytest.raises(ValueError, match="LowerLeg_L, Head"):
        rt.retarget(pos, R, names, b.fps, rt.BANDAI_MAP)


def test_nan_source_names_the_frame(bandai):
    b, pos, R = bandai
    bad = pos.copy()
    bad[12, 3, 1] = np.nan
    with pytest.raises(ValueError, match="src_pos.*frame 12"):
        rt.retarget(bad, R, b.names, b.fps, rt.BANDAI_MAP)


def test_deepmimic_retarget(test_data):
    ch = dm.read_character(test_data / "deepmimic" / "humanoid3d_character.txt")
    clip = dm.read_clip(test_data / "deepmimic" / "humanoid3d_walk.txt", ch).resampled(30.0)
    pos, R = clip.world_joints()
    res = rt.retarget(pos, R, ch.names, 30.0, rt.DEEPMIMIC_MAP)
    err = dict(zip(res.mapped, res.joint_error.mean(0)))
    # measured: hips 16 mm (wider DeepMimic pelvis), knees and ankles <= 25 mm
    assert max(err[j] for j in LEGS) < 0.035
    assert res.joint_error.mean() < 0.1
    _check_placed(res.motion)


def test_optimiser_pulls_the_legs_closer(bandai):
    b, pos, R = bandai
    r1 = rt.retarget(pos[:20], R[:20], b.names, b.fps, rt.BANDAI_MAP, rt.RetargetConfig(iterations=30))
    e0 = rt.retarget(pos[:20], R[:20], b.names, b.fps, rt.BANDAI_MAP).joint_error
    e1 = r1.joint_error
    assert e1[:, :8].mean() < 0.8 * e0[:, :8].mean()  # measured (45 frames, 40 its): 12.6 -> 7.1 mm


def test_retarget_from_files(test_data):
    r = rt.retarget_bvh_file(test_data / "bandai-namco" / "dataset-2_walk_normal_001_cut.bvh", fps=20.0)
    assert r.motion.fps == 20.0 and r.motion.num_frames == 30  # 44 / 30 s at 20 fps
    d = rt.retarget_deepmimic_file(test_data / "deepmimic" / "humanoid3d_walk.txt",
                                   test_data / "deepmimic" / "humanoid3d_character.txt", loop_seconds=3.0)
    assert d.motion.duration >= 3.0 and d.motion.fps == 30.0


def test_feet_ground_keeps_standing_feet_down_and_the_hands_above():
    """A clip that stands for 16 frames and rests on one hand, lower than its feet, for 4:
    "clip" grounds it by the hand and the standing feet float; "feet" puts the standing feet on
    the ground (median 0 over the source's stance frames) and lifts the hand frames just clear."""
    from test_corpus_metrics import _hand_clip

    m = _hand_clip(T=20)  # frames 0-3 on one hand, 5 cm below the standing feet
    names = ["root", "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder", "right_elbow",
             "right_wrist", "left_hip", "left_knee", "left_ankle", "left_shoulder", "left_elbow", "left_wrist"]
    src = np.zeros((20, len(names), 3))
    src[:, :, 2] = 0.6
    src[4:, [names.index("left_ankle"), names.index("right_ankle")], 2] = 0.05  # standing on the feet
    src[:4, names.index("right_wrist"), 2] = 0.0  # on the hand
    src[:4, [names.index("left_ankle"), names.index("right_ankle")], 2] = 0.3
    feet = [g for g in rt.default_geoms() if skeleton.SMPL_JOINT_NAMES[g.body] in ("L_Ankle", "L_Foot", "R_Ankle", "R_Foot")]
    upper = [g for g in rt.default_geoms() if skeleton.SMPL_JOINT_NAMES[g.body] not in rt._LEG_BODIES]
    clip = rt._ground_shift(m, src, names, rt.DEEPMIMIC_MAP, rt.RetargetConfig())
    assert np.ndim(clip) == 0 and np.median(rt.lowest_point(m, feet)[4:] + clip) > 0.04  # standing feet float
    shift = rt._ground_shift(m, src, names, rt.DEEPMIMIC_MAP, rt.RetargetConfig(ground="feet", lift_window_s=0.05))
    assert shift.shape == (20,)
    assert np.median(rt.lowest_point(m, feet)[4:] + shift[4:]) == pytest.approx(0.0, abs=1e-9)
    assert (rt.lowest_point(m, upper) + shift).min() >= -1e-9  # the hand frames lifted clear
    assert np.abs(shift[10:] - shift[-1]).max() < 1e-12  # far from the hand frames: no lift
    with pytest.raises(ValueError, match="RetargetConfig.ground: expected 'clip' or 'feet'"):
        rt.RetargetConfig(ground="hands")


def test_feet_ground_on_a_walk_is_a_constant_shift(test_data):
    ch = dm.read_character(test_data / "deepmimic" / "humanoid3d_character.txt")
    clip = dm.read_clip(test_data / "deepmimic" / "humanoid3d_walk.txt", ch).resampled(30.0)
    pos, R = clip.world_joints()
    a = rt.retarget(pos, R, ch.names, 30.0, rt.DEEPMIMIC_MAP).motion
    b = rt.retarget(pos, R, ch.names, 30.0, rt.DEEPMIMIC_MAP, rt.RetargetConfig(ground="feet")).motion
    dz = b.root_pos[:, 2] - a.root_pos[:, 2]
    assert np.ptp(dz) < 1e-9 and abs(dz[0]) < 0.02  # no lift on a walk, the feet within 2 cm of the old ground
    np.testing.assert_allclose(b.joint_quat, a.joint_quat)
