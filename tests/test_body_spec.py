"""BodyParams: uniform scale (height), per-segment lengths, densities and gains; bad parameters."""

from dataclasses import replace

import numpy as np
import pytest

from warp_physdiff.body import skeleton as sk
from warp_physdiff.body.geometry import GeomType
from warp_physdiff.body.spec import JOINT_DEFAULTS, BodyParams, build_body, default_body, scale_for_height
from warp_physdiff.motion.rotations import quat_to_matrix

NAMES = sk.SMPL_JOINT_NAMES


def test_default_body_shape_and_symmetry():
    b = default_body()
    assert b.names == NAMES and b.num_bodies == 24
    assert list(b.parents) == list(sk.SMPL_PARENTS)
    np.testing.assert_allclose(b.offsets, sk.REST_OFFSETS)
    np.testing.assert_allclose(b.mass[sk.MIRROR_SMPL], b.mass, rtol=1e-12)
    np.testing.assert_allclose(b.com[sk.MIRROR_SMPL], sk.mirror_vectors(b.com), atol=1e-12)
    M = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(b.inertia[sk.MIRROR_SMPL], M @ b.inertia @ M, atol=1e-12)
    assert 1.5 < b.standing_height() < 1.8
    # the feet stand on the lowest point, the crown is the head sphere's top
    head = NAMES.index("Head")
    np.testing.assert_allclose(b.highest_rest_point(), b.rest_joint_positions()[head, 2] + b.geoms[head].size[0])


@pytest.mark.parametrize("s", [0.8, 1.25])
def test_uniform_scale(s):
    a, b = default_body(), build_body(BodyParams(scale=s))
    np.testing.assert_allclose(b.offsets, a.offsets * s, atol=1e-12)
    np.testing.assert_allclose(b.mass, a.mass * s**3, rtol=1e-12)
    np.testing.assert_allclose(b.com, a.com * s, atol=1e-12)
    np.testing.assert_allclose(b.inertia, a.inertia * s**5, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b.standing_height(), a.standing_height() * s, rtol=1e-12)
    for ga, gb in zip(a.geoms, b.geoms):
        np.testing.assert_allclose(gb.size, ga.size * s)
        np.testing.assert_allclose(gb.pos, ga.pos * s)
        np.testing.assert_allclose(gb.quat, ga.quat)


def test_scale_for_height():
    for h in (1.5, 1.8):
        np.testing.assert_allclose(build_body(BodyParams(scale=scale_for_height(h))).standing_height(), h, rtol=1e-12)
    p = BodyParams(segment_scale={"L_Knee": 1.1, "R_Knee": 1.1})
    np.testing.assert_allclose(build_body(replace(p, scale=scale_for_height(1.7, p))).standing_height(), 1.7,
                               rtol=1e-12)
    with pytest.raises(ValueError, match="height"):
        scale_for_height(0.0)


def _capsule_ends(g):
    ax = quat_to_matrix(g.quat)[:, 2] * g.size[1]
    return np.stack([g.pos - ax, g.pos + ax])


def test_segment_scale_lengthens_one_segment_and_its_geometry():
    a = default_body()
    s = 1.2
    b = build_body(BodyParams(segment_scale={"L_Knee": s}))
    knee, hip = NAMES.index("L_Knee"), NAMES.index("L_Hip")
    np.testing.assert_allclose(b.offsets[knee], a.offsets[knee] * s)
    other = [i for i in range(24) if i != knee]
    np.testing.assert_allclose(b.offsets[other], a.offsets[other])
    # the thigh capsule (body L_Hip) stretches along the thigh, keeps its radius
    g0, g1 = a.geoms[hip], b.geoms[hip]
    assert g1.type == GeomType.CAPSULE and g1.size[0] == g0.size[0]
    u = a.offsets[knee] / np.linalg.norm(a.offsets[knee])
    np.testing.assert_allclose(np.sort(_capsule_ends(g1) @ u), np.sort(_capsule_ends(g0) @ u) * s, rtol=0.01)
    # the knee still sits at the same place relative to the capsule's far end
    gap0 = np.linalg.norm(a.offsets[knee]) - (_capsule_ends(g0) @ u).max()
    gap1 = np.linalg.norm(b.offsets[knee]) - (_capsule_ends(g1) @ u).max()
    np.testing.assert_allclose(gap1, gap0 * s, rtol=0.02)
    assert 1.1 < b.mass[hip] / a.mass[hip] < 1.2
    changed = np.flatnonzero(~np.isclose(b.mass, a.mass, rtol=1e-12))
    assert changed.tolist() == [hip]
    np.testing.assert_allclose(b.lowest_rest_point() - a.lowest_rest_point(),
                               (s - 1) * a.offsets[knee, 2], atol=1e-12)
    # both sides: still symmetric
    both = build_body(BodyParams(segment_scale={"L_Knee": s, "R_Knee": s, "L_Elbow": 0.9, "R_Elbow": 0.9}))
    np.testing.assert_allclose(both.mass[sk.MIRROR_SMPL], both.mass, rtol=1e-12)
    np.testing.assert_allclose(both.offsets[sk.MIRROR_SMPL], sk.mirror_vectors(both.offsets), atol=1e-12)
    # a box (the ankle's, along the foot) stretches too
    foot, ankle = NAMES.index("L_Foot"), NAMES.index("L_Ankle")
    c = build_body(BodyParams(segment_scale={"L_Foot": 1.3}))
    assert c.geoms[ankle].size[0] > a.geoms[ankle].size[0]
    np.testing.assert_allclose(c.offsets[foot], a.offsets[foot] * 1.3)


def test_density_gains_and_passive_parameters():
    a = default_body()
    b = build_body(BodyParams(density_scale=0.9, friction=0.7, joint_damping=3.0, armature=0.05,
                              kp_scale=2.0, kd_scale=0.5))
    np.testing.assert_allclose(b.mass, a.mass * 0.9, rtol=1e-12)
    np.testing.assert_allclose(b.com, a.com, atol=1e-12)
    assert all(g.friction == 0.7 for g in b.geoms)
    np.testing.assert_allclose(b.kp, [2.0 * JOINT_DEFAULTS[n][0] for n in NAMES])
    np.testing.assert_allclose(b.kd, [0.5 * JOINT_DEFAULTS[n][1] for n in NAMES])
    np.testing.assert_allclose(b.torque_limit, [JOINT_DEFAULTS[n][2] for n in NAMES])
    np.testing.assert_allclose(b.joint_range, np.deg2rad([JOINT_DEFAULTS[n][3] for n in NAMES]))
    assert b.armature[0] == 0 and np.all(b.armature[1:] == 0.05)
    assert b.damping[0] == 0 and np.all(b.damping[1:] == 3.0)
    assert a.kp[0] == 0 and a.kd[0] == 0  # the free root is not actuated


@pytest.mark.parametrize("bad, field", [
    (BodyParams(scale=0.0), "scale"),
    (BodyParams(scale=float("nan")), "scale"),
    (BodyParams(segment_scale={"Pelvis": 1.1}), "segment_scale"),
    (BodyParams(segment_scale={"L_Knee": -1.0}), "segment_scale"),
    (BodyParams(density_scale=0.0), "density_scale"),
    (BodyParams(kp_scale=-1.0), "kp_scale"),
    (BodyParams(friction=-0.1), "friction"),
    (BodyParams(armature=float("inf")), "armature"),
])
def test_bad_params_name_the_field(bad, field):
    with pytest.raises(ValueError, match=field):
        build_body(bad)
