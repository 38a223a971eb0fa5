"""Bodies from an SMPL model file, with a small synthetic file in SMPL's format written by the test."""

import numpy as np
import pytest

from warp_physdiff.body import skeleton as sk
from warp_physdiff.body.geometry import GeomType
from warp_physdiff.body.smpl_file import body_from_smpl, load_smpl_model, smpl_joints
from warp_physdiff.body.spec import BodyParams, build_body, default_body

NAMES = sk.SMPL_JOINT_NAMES
MAIN = {"Pelvis": "Spine1", "Spine3": "Neck"}
RING_R = 0.04
FRACS = (0.3, 0.4, 0.5, 0.6, 0.7)


def _perp_basis(u):
    a = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    return a, np.cross(u, a)


def _main_child(b):
    kids = [c for c, p in enumerate(sk.SMPL_PARENTS) if p == b]
    if NAMES[b] in MAIN:
        return NAMES.index(MAIN[NAMES[b]])
    return kids[0] if len(kids) == 1 else None


def _subtree(b):
    out = [b]
    for c, p in enumerate(sk.SMPL_PARENTS):
        if p == b:
            out += _subtree(c)
    return out


def _synthetic(path, stretch="L_Ankle", stretch_by=0.1, inflate="L_Hip", inflate_by=0.01):
    """SMPL-format npz (Y up): joint markers, rings around each main segment, blobs at leaves.

    shapedirs: 0 scales the whole mesh by 10 % per unit; 1 moves joint ``stretch`` and its subtree
    along its segment by ``stretch_by`` m (the parent's rings in proportion); 2 inflates the rings
    of body ``inflate`` radially by ``inflate_by`` m.
    """
    J = sk.rest_joint_positions()
    verts, owner_joint, kind, frac = [], [], [], []
    jreg_rows = []
    for j in range(24):  # 6 markers per joint, their mean is the joint
        idx = []
        for axis in range(3):
            for sgn in (-1.0, 1.0):
                d = np.zeros(3)
                d[axis] = 0.01 * sgn
                idx.append(len(verts))
                verts.append(J[j] + d)
                owner_joint.append(j), kind.append("marker"), frac.append(0.0)
        jreg_rows.append(idx)
    radial = {}
    for b in range(24):
        c = _main_child(b)
        if c is None:  # leaf blob
            p = sk.SMPL_PARENTS[b]
            u = (J[b] - J[p]) / np.linalg.norm(J[b] - J[p])
            for k in range(20):
                d = np.random.default_rng(k).normal(size=3)
                verts.append(J[b] + 0.05 * u + 0.03 * d / np.linalg.norm(d))
                owner_joint.append(b), kind.append("blob"), frac.append(0.0)
            continue
        u = (J[c] - J[b]) / np.linalg.norm(J[c] - J[b])
        e1, e2 = _perp_basis(u)
        for f in FRACS:
            for k in range(12):
                a = 2 * np.pi * k / 12
                r = np.cos(a) * e1 + np.sin(a) * e2
                radial[len(verts)] = r
                verts.append(J[b] + f * (J[c] - J[b]) + RING_R * r)
                owner_joint.append(b), kind.append("ring"), frac.append(f)
    verts = np.array(verts)
    V = len(verts)
    jreg = np.zeros((24, V))
    for j, idx in enumerate(jreg_rows):
        jreg[j, idx] = 1.0 / len(idx)
    sd = np.zeros((V, 3, 3))
    sd[:, :, 0] = 0.1 * verts
    s = NAMES.index(stretch)
    p = sk.SMPL_PARENTS[s]
    u = (J[s] - J[p]) / np.linalg.norm(J[s] - J[p])
    moved = set(_subtree(s))
    for v in range(V):
        if owner_joint[v] in moved:
            sd[v, :, 1] = stretch_by * u
        elif kind[v] == "ring" and owner_joint[v] == p:
            sd[v, :, 1] = frac[v] * stretch_by * u
        if kind[v] == "ring" and owner_joint[v] == NAMES.index(inflate):
            sd[v, :, 2] = inflate_by * radial[v]
    kin = np.stack([np.array([2**32 - 1, *sk.SMPL_PARENTS[1:]], dtype=np.int64), np.arange(24)])
    np.savez(path, v_template=sk.zup_to_yup(verts), J_regressor=jreg,
             shapedirs=np.stack([sk.zup_to_yup(sd[:, :, k]) for k in range(3)], axis=-1), kintree_table=kin)
    return path


@pytest.fixture
def smpl_path(tmp_path):
    return _synthetic(tmp_path / "SMPL_TEST.npz")


def _assert_same_body(a, b, rtol=1e-9):
    np.testing.assert_allclose(a.offsets, b.offsets, atol=1e-12)
    np.testing.assert_allclose(a.mass, b.mass, rtol=rtol)
    np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-7, atol=1e-12)
    for ga, gb in zip(a.geoms, b.geoms):
        np.testing.assert_allclose(ga.size, gb.size, atol=1e-12)
        np.testing.assert_allclose(ga.pos, gb.pos, atol=1e-12)


def test_mean_shape_gives_default_body(smpl_path):
    model = load_smpl_model(smpl_path)
    np.testing.assert_allclose(smpl_joints(model), sk.rest_joint_positions(), atol=1e-12)
    _assert_same_body(body_from_smpl(smpl_path), default_body())


def test_uniform_shape_scales_like_body_params(smpl_path):
    body = body_from_smpl(smpl_path, betas=[1.0])
    _assert_same_body(body, build_body(BodyParams(scale=1.1)))
    np.testing.assert_allclose(body.total_mass, default_body().total_mass * 1.1**3, rtol=1e-9)
    # params apply on top
    np.testing.assert_allclose(body_from_smpl(smpl_path, betas=[1.0], params=BodyParams(scale=2.0)).offsets,
                               2.2 * np.asarray(sk.REST_OFFSETS), atol=1e-12)


def test_longer_shin_stretches_its_capsule_only(smpl_path):
    base = default_body()
    body = body_from_smpl(smpl_path, betas=[0.0, 1.0], symmetric=False)
    a, k = NAMES.index("L_Ankle"), NAMES.index("L_Knee")
    L0 = np.linalg.norm(base.offsets[a])
    u = base.offsets[a] / L0
    np.testing.assert_allclose(body.offsets[a], base.offsets[a] + 0.1 * u, atol=1e-12)
    changed = np.flatnonzero(np.any(np.abs(body.offsets - base.offsets) > 1e-12, axis=1))
    assert changed.tolist() == [a]
    s = (L0 + 0.1) / L0
    g0, g1 = base.geoms[k], body.geoms[k]
    assert g1.type == GeomType.CAPSULE
    np.testing.assert_allclose(g1.size[0], g0.size[0], rtol=1e-9)  # girth unchanged
    from warp_physdiff.motion.rotations import quat_to_matrix

    def ends(g):
        ax = quat_to_matrix(g.quat)[:, 2] * g.size[1]
        return np.stack([g.pos - ax, g.pos + ax])

    e0, e1 = ends(g0), ends(g1)
    # along the segment the capsule stretches by the length ratio, across it nothing moves
    np.testing.assert_allclose(np.sort(e1 @ u), np.sort(e0 @ u) * s, atol=1e-9)
    perp = lambda e: e - np.outer(e @ u, u)  # noqa: E731
    np.testing.assert_allclose(np.sort(perp(e1), axis=0), np.sort(perp(e0), axis=0), atol=1e-9)
    for i, (ga, gb) in enumerate(zip(base.geoms, body.geoms)):
        if i != k:
            np.testing.assert_allclose(gb.size, ga.size, atol=1e-12, err_msg=NAMES[i])
            np.testing.assert_allclose(gb.pos, ga.pos, atol=1e-12, err_msg=NAMES[i])
    assert body.mass[k] > base.mass[k]


def test_thicker_thigh_from_the_mesh(smpl_path):
    base = default_body()
    h, rh = NAMES.index("L_Hip"), NAMES.index("R_Hip")
    ratio = (RING_R + 0.02) / RING_R
    body = body_from_smpl(smpl_path, betas=[0.0, 0.0, 2.0], symmetric=False)
    np.testing.assert_allclose(body.offsets, base.offsets, atol=1e-12)
    np.testing.assert_allclose(body.geoms[h].size[0], base.geoms[h].size[0] * ratio, rtol=1e-9)
    # the capsule is almost along the segment: its length barely changes
    np.testing.assert_allclose(body.geoms[h].size[1], base.geoms[h].size[1], rtol=1e-6)
    np.testing.assert_allclose(body.geoms[rh].size, base.geoms[rh].size, rtol=1e-9)
    sym = body_from_smpl(smpl_path, betas=[0.0, 0.0, 2.0])
    for i in (h, rh):
        np.testing.assert_allclose(sym.geoms[i].size[0], base.geoms[i].size[0] * (1 + ratio) / 2, rtol=1e-9)
    np.testing.assert_allclose(sym.mass[sk.MIRROR_SMPL], sym.mass, rtol=1e-12)


def test_bad_files_and_betas(tmp_path, smpl_path):
    with pytest.raises(ValueError, match="betas"):
        body_from_smpl(smpl_path, betas=np.zeros(4))
    with pytest.raises(ValueError, match="path"):
        load_smpl_model(tmp_path / "none.npz")
    z = dict(np.load(smpl_path))
    np.savez(tmp_path / "nokey.npz", **{k: v for k, v in z.items() if k != "shapedirs"})
    with pytest.raises(ValueError, match="shapedirs"):
        load_smpl_model(tmp_path / "nokey.npz")
    kt = z["kintree_table"].copy()
    kt[0, 5] = 1
    np.savez(tmp_path / "tree.npz", **{**z, "kintree_table": kt})
    with pytest.raises(ValueError, match="kintree_table"):
        load_smpl_model(tmp_path / "tree.npz")
    np.savez(tmp_path / "jreg.npz", **{**z, "J_regressor": z["J_regressor"][:, :-1]})
    with pytest.raises(ValueError, match="J_regressor"):
        load_smpl_model(tmp_path / "jreg.npz")


def test_cli_export_mjcf_from_smpl_file(smpl_path, tmp_path):
    from warp_physdiff.body.mjcf import from_mjcf
    from warp_physdiff.cli import main

    out = tmp_path / "smpl.xml"
    assert main(["export-mjcf", "--out", str(out), "--smpl-model", str(smpl_path), "--betas", "1.0"]) == 0
    np.testing.assert_allclose(from_mjcf(out).offsets, build_body(BodyParams(scale=1.1)).offsets, atol=1e-8)
    assert main(["export-mjcf", "--out", str(out), "--smpl-model", str(smpl_path), "--height", "1.7"]) == 0
    np.testing.assert_allclose(from_mjcf(out).standing_height(), 1.7, rtol=1e-7)
