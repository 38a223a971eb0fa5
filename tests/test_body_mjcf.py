"""MJCF export and import: round trips, PHC's reference file, MuJoCo's compiled model, bad input."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from warp_physdiff.body import skeleton as sk
from warp_physdiff.body.geometry import default_geoms
from warp_physdiff.body.mjcf import PHC_BODY_ALIASES, PHC_CONTACT_EXCLUDES, from_mjcf, to_mjcf
from warp_physdiff.body.spec import JOINT_DEFAULTS, BodyParams, build_body, default_body
from warp_physdiff.motion import rotations as rot

SPEC_ARRAYS = ("parents", "offsets", "mass", "com", "inertia", "kp", "kd", "torque_limit",
               "joint_range", "armature", "damping")


def _assert_same_geoms(a, b, atol=1e-7):
    assert len(a) == len(b)
    for ga, gb in zip(a, b):
        assert (ga.body, ga.type) == (gb.body, gb.type)
        np.testing.assert_allclose(ga.size, gb.size, atol=atol)
        np.testing.assert_allclose(ga.pos, gb.pos, atol=atol)
        # q and -q are the same orientation
        assert min(np.abs(ga.quat - gb.quat).max(), np.abs(ga.quat + gb.quat).max()) < 1e-6
        np.testing.assert_allclose(ga.density, gb.density, rtol=1e-7)
        np.testing.assert_allclose(ga.friction, gb.friction, rtol=1e-7)


def _assert_same_spec(a, b):
    assert a.names == b.names
    for f in SPEC_ARRAYS:
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-7, atol=1e-9, err_msg=f)
    _assert_same_geoms(a.geoms, b.geoms)


@pytest.mark.parametrize("params", [
    BodyParams(),
    BodyParams(scale=1.13, segment_scale={"L_Knee": 1.2, "R_Elbow": 0.9}, density_scale=0.95, friction=0.8,
               joint_damping=2.5, armature=0.05, kp_scale=1.5, kd_scale=0.5),
])
def test_round_trip_reproduces_spec(params, tmp_path):
    spec = build_body(params)
    xml = to_mjcf(spec, actuators=True, joint_limits=True, contact_excludes=PHC_CONTACT_EXCLUDES)
    _assert_same_spec(from_mjcf(xml), spec)
    path = tmp_path / "body.xml"
    path.write_text(to_mjcf(spec))
    _assert_same_spec(from_mjcf(path), spec)
    _assert_same_spec(from_mjcf(str(path)), spec)


def test_mujoco_compiles_same_mass_and_inertia():
    spec = build_body(BodyParams(scale=0.95, segment_scale={"Neck": 1.3}))
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec))
    assert m.nbody == 25 and m.nq == 7 + 23 * 4 and m.nv == 6 + 23 * 3
    np.testing.assert_allclose(m.body_mass[1:].sum(), spec.total_mass, rtol=1e-7)
    for k, i in enumerate(sk.DFS_TO_SMPL):
        b = k + 1  # MuJoCo body 0 is the world
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) == spec.names[i]
        np.testing.assert_allclose(m.body_mass[b], spec.mass[i], rtol=1e-7)
        np.testing.assert_allclose(m.body_ipos[b], spec.com[i], atol=1e-8)
        R = rot.quat_to_matrix(m.body_iquat[b])
        np.testing.assert_allclose(R @ np.diag(m.body_inertia[b]) @ R.T, spec.inertia[i], rtol=1e-6, atol=1e-9)


def test_actuators_and_excludes_compile():
    spec = default_body()
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec, actuators=True, contact_excludes=PHC_CONTACT_EXCLUDES,
                                               joint_limits=True))
    assert m.nu == 69 and m.nexclude == len(PHC_CONTACT_EXCLUDES)
    # cone limits: the largest per-axis limit, capped at pi
    for name, theta in (("L_Knee", np.pi), ("Spine1", np.deg2rad(60)), ("L_Foot", np.pi / 2)):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert m.jnt_limited[j] and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL
        np.testing.assert_allclose(m.jnt_range[j], [0.0, theta], rtol=1e-8)
    d = mujoco.MjData(m)
    u = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "L_Knee_y")
    d.ctrl[u] = 123.0
    mujoco.mj_forward(m, d)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "L_Knee")
    dof = m.jnt_dofadr[j]
    np.testing.assert_allclose(d.qfrc_actuator[dof:dof + 3], [0.0, 123.0, 0.0], atol=1e-9)
    assert np.count_nonzero(d.qfrc_actuator) == 1
    knee = sk.SMPL_JOINT_NAMES.index("L_Knee")
    np.testing.assert_allclose(m.actuator_ctrlrange[u], [-spec.torque_limit[knee], spec.torque_limit[knee]])


def test_reference_xml_loads_as_phc(shared_dir):
    path = shared_dir / "reference" / "phc_smpl_humanoid.xml"
    spec = from_mjcf(path, up_axis="y")
    # offsets: PHC's, converted to Z up, before symmetrisation
    np.testing.assert_allclose(spec.offsets, sk.yup_to_zup(sk.PHC_REST_OFFSETS_YUP), atol=1e-12)
    _assert_same_geoms(spec.geoms, default_geoms(symmetric=False), atol=1e-12)
    # masses and inertias agree with MuJoCo's compilation of the same file
    m = mujoco.MjModel.from_xml_path(str(path))
    inv = {v: k for k, v in PHC_BODY_ALIASES.items()}
    for i, name in enumerate(sk.SMPL_JOINT_NAMES):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, inv.get(name, name))
        np.testing.assert_allclose(spec.mass[i], m.body_mass[b], rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(spec.com[i], sk.yup_to_zup(m.body_ipos[b]), atol=1e-9, err_msg=name)
        np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(spec.inertia[i])), np.sort(m.body_inertia[b]),
                                   rtol=1e-6, err_msg=name)
    np.testing.assert_allclose(spec.total_mass, m.body_mass.sum(), rtol=1e-9)
    # the per-axis ranges of JOINT_DEFAULTS are PHC's hinge ranges (clipped to +-180 degrees)
    for i, name in enumerate(sk.SMPL_JOINT_NAMES[1:], start=1):
        np.testing.assert_allclose(np.clip(np.rad2deg(spec.joint_range[i]), -180, 180),
                                   JOINT_DEFAULTS[name][3], err_msg=name)
    np.testing.assert_allclose(spec.armature[1:], 0.01)


def test_ball_cone_limit_and_defaults():
    xml = to_mjcf(default_body(), joint_limits=True).split("  <custom>")[0] + "</mujoco>\n"
    spec = from_mjcf(xml)  # no joint_params: gains from JOINT_DEFAULTS, cone -> every axis
    for i, name in enumerate(sk.SMPL_JOINT_NAMES):
        assert spec.kp[i] == JOINT_DEFAULTS[name][0] and spec.torque_limit[i] == JOINT_DEFAULTS[name][2]
        if i:
            theta = min(np.deg2rad(np.max(np.abs(JOINT_DEFAULTS[name][3]))), np.pi)
            np.testing.assert_allclose(spec.joint_range[i], [[-theta, theta]] * 3, rtol=1e-8)


def _phc_like(body_xml: str) -> str:
    return f'<mujoco><worldbody>{body_xml}</worldbody></mujoco>'


def test_bad_input_names_the_culprit(tmp_path):
    xml = to_mjcf(default_body())
    with pytest.raises(ValueError, match="'slide'.*L_Knee|L_Knee.*'slide'"):
        from_mjcf(xml.replace('<joint name="L_Knee" type="ball"', '<joint name="L_Knee" type="slide"'))
    with pytest.raises(ValueError, match="L_Elbow"):
        from_mjcf(xml.replace('name="L_Elbow"', 'name="L_Elbow2"'))
    # a missing body (cut the whole right hand subtree)
    start = xml.index('<body name="R_Hand"')
    end = xml.index("</body>", start) + len("</body>")
    with pytest.raises(ValueError, match="R_Hand"):
        from_mjcf(xml[:start] + xml[end:])
    with pytest.raises(ValueError, match="cylinder"):
        from_mjcf(xml.replace('type="capsule"', 'type="cylinder"', 1))
    with pytest.raises(ValueError, match="up_axis"):
        from_mjcf(xml, up_axis="x")
    with pytest.raises(ValueError, match="xml_or_path"):
        from_mjcf(tmp_path / "nothing.xml")
    with pytest.raises(ValueError, match="hinge"):
        from_mjcf(_phc_like('<body name="Pelvis"><freejoint/><geom size="0.1"/>'
                            '<body name="L_Hip"><joint type="hinge" axis="1 1 0"/><joint type="hinge" axis="0 0 1"/>'
                            '<joint type="hinge" axis="1 0 0"/><geom size="0.1"/></body></body>'))
    with pytest.raises(ValueError, match="contact_excludes"):
        to_mjcf(default_body(), contact_excludes=[("L_Knee", "Nose")])


def test_cli_export_mjcf(tmp_path):
    from warp_physdiff.cli import main

    out = tmp_path / "tall.xml"
    assert main(["export-mjcf", "--out", str(out), "--height", "1.8", "--actuators"]) == 0
    spec = from_mjcf(out)
    np.testing.assert_allclose(spec.standing_height(), 1.8, rtol=1e-7)
    assert mujoco.MjModel.from_xml_path(str(out)).nu == 69
    assert main(["export-mjcf", "--out", str(out), "--betas", "1.0"]) == 2  # betas need a model file
