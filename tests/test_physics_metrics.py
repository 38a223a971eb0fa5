"""Physics metrics against hand-computed cases and brute-force geometry."""

import numpy as np
import pytest

from _features_synth import J, gait, standing
from warp_physdiff.body.geometry import GeomType
from warp_physdiff.body.spec import default_body
from warp_physdiff.metrics import physics as pm
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion


def _brute_lowest(joints, gquat, body):
    """Lowest point per geom from explicit points: box corners, capsule end spheres, sphere."""
    out = []
    for g in body.geoms:
        qb = gquat[g.body]
        c = joints[g.body] + rot.quat_rotate(qb, g.pos)
        R = rot.quat_to_matrix(rot.quat_mul(qb, g.quat))
        if g.type == GeomType.SPHERE:
            out.append(c[2] - g.size[0])
        elif g.type == GeomType.CAPSULE:
            ends = [c + s * g.size[1] * R[:, 2] for s in (-1, 1)]
            out.append(min(e[2] for e in ends) - g.size[0])
        else:
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            corners = c + (signs * g.size) @ R.T
            out.append(corners[:, 2].min())
    return np.array(out)


def test_geom_lowest_points_against_brute_force():
    rng = np.random.default_rng(0)
    body = default_body()
    q = rot.quat_normalize(rng.normal(size=(3, 24, 4)))
    m = Motion(20.0, rng.normal(size=(3, 3)), q)
    low = pm.geom_lowest_points(m.joints, m.global_quat, body)
    assert low.shape == (3, len(body.geoms))
    for t in range(3):
        np.testing.assert_allclose(low[t], _brute_lowest(m.joints[t], m.global_quat[t], body), atol=1e-12)
    assert {g.type for g in body.geoms} == {GeomType.SPHERE, GeomType.CAPSULE, GeomType.BOX}


def test_torch_lowest_points_match_numpy_and_differentiate():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(2)
    m = Motion(20.0, rng.normal(size=(4, 3)), rot.quat_normalize(rng.normal(size=(4, 24, 4))))
    j = torch.tensor(m.joints, requires_grad=True)
    low = pm.body_lowest_points(j, torch.as_tensor(m.global_quat))
    np.testing.assert_allclose(low.detach().numpy(), pm.body_lowest_points(m.joints, m.global_quat), atol=1e-12)
    low.min(-1).values.sum().backward()
    assert j.grad[..., 2].sum().item() == pytest.approx(4.0)  # d(lowest)/dz of its body's origin


def test_standing_on_ground_is_zero():
    r = pm.physics_metrics(standing())
    assert r.penetrate[0] == r.floating[0] == r.skate[0] == r.phys_err[0] == 0.0
    assert r.contact_fraction[0] == 1.0


def test_hovering_3cm_floats_25mm():
    r = pm.physics_metrics(standing(lift=0.03))
    np.testing.assert_allclose([r.penetrate[0], r.floating[0], r.skate[0]], [0.0, 25.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(r.phys_err[0], 25.0, atol=1e-9)


def test_hover_within_tolerance_is_free():
    r = pm.physics_metrics(standing(lift=0.004))
    assert r.floating[0] == 0.0 and r.penetrate[0] == 0.0


def test_sinking_2cm_penetrates_15mm():
    r = pm.physics_metrics(standing(lift=-0.02))
    np.testing.assert_allclose([r.penetrate[0], r.floating[0], r.skate[0]], [15.0, 0.0, 0.0], atol=1e-9)


def test_per_frame_average():
    # 10 frames on the ground then 10 hovering 3 cm (to the clip's end: no landing, no flight)
    a, b = standing(T=10), standing(T=10, lift=0.03)
    m = Motion(20.0, np.concatenate([a.root_pos, b.root_pos]), np.concatenate([a.joint_quat, b.joint_quat]))
    r = pm.physics_metrics(m)
    np.testing.assert_allclose(r.floating[0], 25.0 * 10 / 20, atol=1e-9)


def test_skating_foot_known_displacement():
    # right leg raised 45 deg forward, the left foot slides along +X at 0.3 m/s: 15 mm per 20 fps pair
    T, v = 12, 0.3
    q = rot.quat_identity((T, 24))
    q[:, J["R_Hip"]] = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), -np.pi / 4)
    root = np.zeros((T, 3))
    root[:, 0] = v * np.arange(T) / 20.0
    m = Motion(20.0, root, q)
    low = pm.body_lowest_points(m.joints, m.global_quat).min(-1)
    m = Motion(20.0, root - np.array([0, 0, low[0]]), q)
    contact = pm.foot_contacts(m.joints, m.global_quat)
    assert contact[:, :2].all() and not contact[:, 2:].any()  # left foot down, right foot up
    r = pm.physics_metrics(m)
    np.testing.assert_allclose(r.skate[0], 1000 * v / 20.0, atol=1e-9)
    np.testing.assert_allclose(r.phys_err[0], r.skate[0], atol=1e-9)
    np.testing.assert_allclose(r.skate_touching[0], r.skate[0], atol=1e-9)  # the sliding foot is on the ground
    # raised 1 cm: still in contact by the 2 cm rule, so the same Skate, but none of it touching
    up = pm.physics_metrics(Motion(20.0, m.root_pos + np.array([0, 0, 0.01]), q))
    np.testing.assert_allclose(up.skate[0], 1000 * v / 20.0, atol=1e-9)
    assert up.skate_touching[0] == 0.0 and up.mean()["Skate (feet touching)"] == 0.0
    # the same motion at 30 fps is resampled to 20 fps: same per-pair displacement
    root30 = np.zeros((18, 3))
    root30[:, 0] = v * np.arange(18) / 30.0
    m30 = Motion(30.0, root30 + (m.root_pos[0] - root[0]), np.repeat(q[:1], 18, 0))
    np.testing.assert_allclose(pm.physics_metrics(m30).skate[0], 1000 * v / 20.0, atol=1e-9)


def _jump(T_stand=8, flight_s=0.4, hover=False):
    fps = 20.0
    n = int(round(flight_s * fps)) - 1  # airborne frames strictly between take-off and landing
    t = np.arange(1, n + 1) / fps
    v0 = 9.81 * flight_s / 2
    z = v0 * t - 0.5 * 9.81 * t * t
    if hover:
        z = np.full_like(z, z.max())
    base = standing(T=1).root_pos[0]
    root = np.concatenate([np.tile(base, (T_stand, 1)), base + np.stack([0 * z, 0 * z, z], -1), np.tile(base, (T_stand, 1))])
    return Motion(fps, root, rot.quat_identity((len(root), 24)))


def test_flight_phase_of_a_jump_is_not_float():
    r = pm.physics_metrics(_jump())
    assert r.floating[0] == 0.0
    assert r.float_all[0] > 10.0
    assert r.flight_fraction[0] > 0.0
    no_rule = pm.physics_metrics(_jump(), config=pm.PhysicsMetricsConfig(exclude_flight=False))
    np.testing.assert_allclose(no_rule.floating[0], r.float_all[0])


def test_hovering_between_contacts_is_float():
    r = pm.physics_metrics(_jump(hover=True))
    assert r.flight_fraction[0] == 0.0
    np.testing.assert_allclose(r.floating[0], r.float_all[0])
    assert r.floating[0] > 10.0


def test_long_airborne_run_is_not_flight():
    r = pm.physics_metrics(_jump(flight_s=1.2))  # a 1.2 s flight: over max_flight_s = 1 s
    assert r.flight_fraction[0] == 0.0 and r.floating[0] > 0


def test_short_hover_plateau_is_float():
    # three frames 3 cm up between standing frames, the pelvis not falling: Float counts them
    base = standing(T=1).root_pos[0]
    root = np.tile(base, (12, 1))
    root[5:8, 2] += 0.03
    r = pm.physics_metrics(Motion(20.0, root, rot.quat_identity((12, 24))))
    assert r.flight_fraction[0] == 0.0
    np.testing.assert_allclose(r.floating[0], 25.0 * 3 / 12, atol=1e-9)


def test_flight_rule_threshold():
    # the same airborne run passes or fails with the required fall acceleration
    m = _jump(flight_s=0.3)
    low = pm.body_lowest_points(m.joints, m.global_quat).min(-1)
    z = m.joints[:, 0, 2]
    assert pm.flight_frames(low, z, 20.0).sum() == 5
    strict = pm.PhysicsMetricsConfig(min_fall_accel=20.0)
    assert pm.flight_frames(low, z, 20.0, strict).sum() == 0


def test_batch_matches_single_and_mean():
    ms = [standing(lift=0.03), standing(lift=-0.02), gait(T=30)]
    r = pm.physics_metrics(ms)
    for i, m in enumerate(ms):
        np.testing.assert_allclose(pm.physics_metrics(m).phys_err[0], r.phys_err[i])
    assert r.mean()["Phys-Err"] == pytest.approx(np.mean(r.phys_err))


def test_bad_input_raises():
    m = gait(T=20, fps=20.0)
    j = np.stack([m.joints, m.joints])
    q = np.stack([m.global_quat, m.global_quat])
    j[1, 4, 0, 0] = np.inf
    with pytest.raises(ValueError, match=r"joints\[1\].*frame 4"):
        pm.physics_metrics_arrays(j, q, 20.0)
    with pytest.raises(ValueError, match="global_quat: expected shape"):
        pm.physics_metrics_arrays(j, q[:, :, :10], 20.0)
    with pytest.raises(ValueError, match="fps"):
        pm.physics_metrics_arrays(m.joints, m.global_quat, 30.0)
    with pytest.raises(ValueError, match="PhysicsMetricsConfig.tolerance"):
        pm.physics_metrics(m, config=pm.PhysicsMetricsConfig(tolerance=-0.001))


def test_lowest_points_match_mujoco_geometry():
    """Geoms placed by our FK agree with MuJoCo's placement of the exported MJCF model."""
    mujoco = pytest.importorskip("mujoco")
    from warp_physdiff.body import skeleton as sk
    from warp_physdiff.body.mjcf import to_mjcf

    body = default_body()
    model = mujoco.MjModel.from_xml_string(to_mjcf(body))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    q = rot.quat_normalize(rng.normal(size=(1, 24, 4)))
    m = Motion(20.0, np.array([[0.3, -0.2, 1.1]]), q)
    qpos = np.concatenate([m.root_pos[0], m.joint_quat[0, 0]] + [m.joint_quat[0, sk.DFS_TO_SMPL[k]] for k in range(1, 24)])
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    ours = pm.body_lowest_points(m.joints, m.global_quat, body)[0]
    checked = 0
    for gi in range(model.ngeom):
        b = model.geom_bodyid[gi]
        if b == 0:
            continue  # the floor
        smpl = sk.DFS_TO_SMPL[b - 1]
        R = data.geom_xmat[gi].reshape(3, 3)
        c, s = data.geom_xpos[gi], model.geom_size[gi]
        t = model.geom_type[gi]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = c[2] - s[0]
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            low = c[2] - abs(R[2, 2]) * s[1] - s[0]
        else:
            low = c[2] - np.abs(R[2]) @ s
        np.testing.assert_allclose(ours[smpl], low, atol=1e-6)
        checked += 1
    assert checked == 24
