"""USD export: validity, round trip of joint transforms through UsdSkel, skinning, bad input."""

import os

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdSkel, UsdUtils  # noqa: E402

from warp_physdiff.body import skeleton as sk  # noqa: E402
from warp_physdiff.body.spec import BodyParams, build_body, default_body  # noqa: E402
from warp_physdiff.export.usd import UsdExportOptions, export_usd  # noqa: E402
from warp_physdiff.motion import rotations as rot  # noqa: E402
from warp_physdiff.motion.motion import Motion  # noqa: E402


def _motion(T=12, seed=0, name="", fps=30.0, offsets=None):
    rng = np.random.default_rng(seed)
    q = rot.quat_from_rotvec(rng.normal(scale=0.6, size=(T, 24, 3)))
    root = np.cumsum(rng.normal(scale=0.05, size=(T, 3)), axis=0) + [0.0, 0.0, 0.9]
    kw = {} if offsets is None else {"offsets": offsets}
    return Motion(fps, root, q, name=name, **kw)


def _validation_errors(path):
    """Errors of USD's validators: UsdUtils.ComplianceChecker where present, else UsdValidation."""
    if hasattr(UsdUtils, "ComplianceChecker"):
        c = UsdUtils.ComplianceChecker(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                                       skipVariants=False, verbose=False)
        c.CheckCompliance(str(path))
        return list(c.GetErrors()) + list(c.GetFailedChecks())
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errs = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errs]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_file_is_valid_and_has_the_prims(tmp_path, suffix):
    path = export_usd([_motion(name="walk"), _motion(T=7, seed=1, name="walk")], tmp_path / f"out{suffix}")
    assert _validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 11.0)
    roots = [p for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
    assert [str(p.GetPath()) for p in roots] == ["/World/walk", "/World/walk_1"]
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/World/walk/Skeleton"))
    joints = list(skel.GetJointsAttr().Get())
    assert [j.split("/")[-1] for j in joints] == list(sk.SMPL_JOINT_NAMES)
    assert joints[sk.SMPL_JOINT_NAMES.index("L_Knee")] == "Pelvis/L_Hip/L_Knee"
    assert UsdSkel.Topology(joints).Validate()[0]
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/World/walk/Animation"))
    for attr in (anim.GetRotationsAttr(), anim.GetTranslationsAttr(), anim.GetScalesAttr()):
        assert attr.GetTimeSamples() == [float(t) for t in range(12)]
    assert UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets() == [anim.GetPath()]
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 2 * 24


def test_validator_catches_a_broken_file(tmp_path):
    """The validation function is not vacuous: a stage without stage metadata or bindings fails."""
    path = tmp_path / "broken.usda"
    stage = Usd.Stage.CreateNew(str(path))
    mesh = UsdGeom.Mesh.Define(stage, "/Mesh")
    mesh.GetPrim().CreateAttribute("primvars:skel:jointIndices", pxr.Sdf.ValueTypeNames.IntArray).Set([0])
    stage.Save()
    assert _validation_errors(path)


def test_round_trip_joint_transforms_match_forward_kinematics(tmp_path):
    offsets = build_body(BodyParams(scale=1.1)).offsets
    motions = [_motion(T=20, seed=2, name="a"), _motion(T=15, seed=3, name="b", offsets=offsets)]
    spacing = 1.5
    path = export_usd(motions, tmp_path / "rt.usda", UsdExportOptions(spacing=spacing))
    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    for i, m in enumerate(motions):
        root = UsdSkel.Root(stage.GetPrimAtPath(f"/World/{m.name}"))
        cache.Populate(root, Usd.PrimDefaultPredicate)
        query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(f"/World/{m.name}/Skeleton")))
        assert query
        for t in range(m.num_frames):
            xf = UsdGeom.XformCache(Usd.TimeCode(t))
            world = query.ComputeJointWorldTransforms(xf)
            pos = np.array([w.ExtractTranslation() for w in world])
            np.testing.assert_allclose(pos, m.joints[t] + [0.0, i * spacing, 0.0], atol=1e-3)
            # orientations too: USD row-vector matrices are the transposes of ours
            R = np.array([np.array(w.ExtractRotationMatrix()).T for w in world])
            np.testing.assert_allclose(R, rot.quat_to_matrix(m.global_quat[t]), atol=1e-5)
        # a shorter motion holds its last frame beyond its end
        last = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(19)))
        np.testing.assert_allclose(np.array([w.ExtractTranslation() for w in last]),
                                   m.joints[-1] + [0.0, i * spacing, 0.0], atol=1e-3)


def test_meshes_and_skinning(tmp_path):
    m = _motion(T=5, seed=4, name="m")
    path = export_usd(m, tmp_path / "skin.usdc", UsdExportOptions(capsule_sections=8))
    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/World/m"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel_query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/World/m/Skeleton")))
    body = default_body()
    rest = sk.rest_joint_positions(m.offsets)
    for j, name in enumerate(sk.SMPL_JOINT_NAMES):
        prim = stage.GetPrimAtPath(f"/World/m/Body/{name}")
        mesh = UsdGeom.Mesh(prim)
        pts = np.array(mesh.GetPointsAttr().Get())
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
        idx = np.array(mesh.GetFaceVertexIndicesAttr().Get())
        assert len(pts) > 0 and counts.sum() == len(idx) and idx.min() >= 0 and idx.max() < len(pts)
        assert set(np.unique(idx)) == set(range(len(pts)))  # no unused vertices
        binding = UsdSkel.BindingAPI(prim)
        ji = np.array(binding.GetJointIndicesPrimvar().Get())
        jw = np.array(binding.GetJointWeightsPrimvar().Get())
        size = binding.GetJointWeightsPrimvar().GetElementSize()
        assert len(jw) == len(pts) * size and len(ji) == len(jw)
        np.testing.assert_allclose(jw.reshape(len(pts), size).sum(axis=1), 1.0)
        assert np.all(ji == j)
        # rigid skinning follows the body: skinned points = R_j(t) (p - rest_j) + joint_j(t)
        sq = cache.GetSkinningQuery(prim)
        assert not sq.IsRigidlyDeformed() and binding.GetJointIndicesPrimvar().GetInterpolation() == "vertex"
        for t in (0, 4):
            xforms = skel_query.ComputeSkinningTransforms(Usd.TimeCode(t))
            skinned = pxr.Vt.Vec3fArray(mesh.GetPointsAttr().Get())
            assert sq.ComputeSkinnedPoints(xforms, skinned, Usd.TimeCode(t))
            R = rot.quat_to_matrix(m.global_quat[t, j])
            expect = (pts - rest[j]) @ R.T + m.joints[t, j]
            np.testing.assert_allclose(np.array(skinned), expect, atol=1e-4)
        # the mesh is the body's geometry: its bind-pose bounding box matches the geoms'
        lo = min(((rest[g.body] + g.pos)[2] - g.size[0]) for g in body.geoms if g.body == j and g.type == 0) \
            if any(g.body == j and g.type == 0 for g in body.geoms) else None
        if lo is not None:
            np.testing.assert_allclose(pts[:, 2].min(), lo, atol=1e-5)


def test_bad_input_raises_before_writing(tmp_path):
    with pytest.raises(ValueError, match="motions"):
        export_usd([], tmp_path / "x.usda")
    empty = _motion()
    empty.root_pos, empty.joint_quat = empty.root_pos[:0], empty.joint_quat[:0]
    with pytest.raises(ValueError, match="empty motion"):
        export_usd([_motion(), empty], tmp_path / "x.usda")
    with pytest.raises(ValueError, match="fps"):
        export_usd([_motion(), _motion(fps=20.0)], tmp_path / "x.usda")
    with pytest.raises(ValueError, match="path"):
        export_usd(_motion(), tmp_path / "x.txt")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="path"):
        export_usd(_motion(), blocker / "sub" / "x.usda")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # running as root: permissions are not enforced
            pytest.skip("directory permissions are not enforced for this user")
        with pytest.raises(ValueError, match="not writable"):
            export_usd(_motion(), ro / "x.usda")
    finally:
        ro.chmod(0o700)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "ro"]
    assert list(ro.iterdir()) == []


def test_cli_export_usd(tmp_path, capsys):
    from warp_physdiff.cli import main
    from warp_physdiff.motion.motion import save_motions

    _motion(name="one").save(tmp_path / "one.npz")
    save_motions([_motion(seed=5, name="b0"), _motion(seed=6, name="b1")], tmp_path / "batch.npz")
    out = tmp_path / "sub" / "out.usda"
    assert main(["export-usd", str(tmp_path / "one.npz"), str(tmp_path / "batch.npz"), "--out", str(out),
                 "--spacing", "2"]) == 0
    stage = Usd.Stage.Open(str(out))
    roots = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
    assert roots == ["/World/one", "/World/b0", "/World/b1"]
    xf = UsdGeom.Xformable(stage.GetPrimAtPath("/World/b1")).ComputeLocalToWorldTransform(Usd.TimeCode(0))
    np.testing.assert_allclose(np.array(xf.ExtractTranslation()), [0.0, 4.0, 0.0])
    assert main(["export-usd", str(tmp_path / "one.npz"), "--out", str(tmp_path / "x.obj")]) == 2
    assert "--out: expected a file name ending in .usda" in capsys.readouterr().err
