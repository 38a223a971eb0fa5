"""Ground contact: a capsule comes to rest, a box slides its Coulomb distance, the humanoid lands."""

from __future__ import annotations

import numpy as np

from warp_physdiff.body.geometry import Geom, GeomType
from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator, rigid_body_spec

CONFIG = SimConfig()  # the default substeps are the ones these tests pass at


def _sim(spec, n=1, config=CONFIG):
    sim = Simulator(Model.from_spec(spec, n, config=config))
    return sim, sim.make_state(), sim.make_state(), sim.make_control()


def test_default_substeps():
    assert CONFIG.substeps == 2 and CONFIG.steps_per_control == 4
    assert abs(CONFIG.dt - 1.0 / 120.0) < 1e-15


def test_capsule_drop_comes_to_rest():
    horizontal = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    tilted = rot.quat_from_axis_angle(np.array([1.0, 1.0, 0.0]) / np.sqrt(2), 0.4)
    caps = [Geom(0, GeomType.CAPSULE, np.array([0.05, 0.15, 0.0]), np.zeros(3), quat, 1000.0, 1.0)
            for quat in (horizontal, tilted)]
    for g in caps:
        sim, a, b, c = _sim(rigid_body_spec(g))
        q = sim.model.rest_q()
        q[2] += 0.5  # lowest point 0.5 m above the ground
        sim.reset(a, [0], q[None])
        for _ in range(30):  # 1 s
            sim.step(a, b, c)
            a, b = b, a
        pen = sim.ground_penetration(a)[0]
        v = np.abs(a.body_lin_vel.numpy()[0]).max()
        # every point of a capsule moves slower than its centre plus |w| (r + half length)
        w = np.linalg.norm(a.body_ang_vel.numpy()[0])
        assert pen <= 5e-3, pen
        assert v + w * 0.2 < 1e-2, (v, w)
        assert a.nonfinite.numpy()[0] == 0


def test_box_slides_coulomb_distance():
    mu, v0, g = 0.5, 2.0, 9.81
    box = Geom(0, GeomType.BOX, np.array([0.1, 0.1, 0.1]), np.zeros(3), np.array([1.0, 0, 0, 0]), 500.0, mu)
    sim, a, b, c = _sim(rigid_body_spec(box))
    for _ in range(15):  # settle onto the ground
        sim.step(a, b, c)
        a, b = b, a
    q = a.q.numpy().astype(np.float64)
    qd = np.zeros((1, 6))
    qd[0, 0] = v0
    sim.reset(a, [0], q, qd)
    x0 = q[0, 0]
    for _ in range(30):
        sim.step(a, b, c)
        a, b = b, a
    assert abs(a.qd.numpy()[0, 0]) < 1e-3
    dist = a.q.numpy()[0, 0] - x0
    expected = v0 ** 2 / (2 * mu * g)
    assert abs(dist - expected) <= 0.1 * expected, (dist, expected)


def test_humanoid_tpose_drop_comes_to_rest():
    sim, a, b, c = _sim(default_body())
    q = sim.model.rest_q()
    q[2] += 0.3
    q[3:7] = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.5)  # tilted: it falls over
    sim.reset(a, [0], q[None])
    for _ in range(90):  # 3 s
        sim.step(a, b, c)
        a, b = b, a
    s = a.numpy()
    assert s["nonfinite"][0] == 0 and np.all(np.isfinite(s["q"]))
    assert s["q"][0, 2] < 0.3  # lying on the ground
    assert np.linalg.norm(s["body_lin_vel"][0], axis=-1).max() < 1e-2
    assert sim.ground_penetration(a)[0] < 1e-2


def test_too_many_contact_points_on_one_body_is_rejected():
    import pytest

    from dataclasses import replace

    box = Geom(0, GeomType.BOX, np.array([0.1, 0.1, 0.1]), np.zeros(3), np.array([1.0, 0, 0, 0]), 500.0, 1.0)
    spec = rigid_body_spec(box)
    three = replace(spec, geoms=(box, box, box))  # 24 corner points
    with pytest.raises(ValueError, match="contact points"):
        Model.from_spec(three, 1)
