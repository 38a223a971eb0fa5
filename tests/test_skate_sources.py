"""The skate split (sliding / rolling / chatter) on synthetic feet with known motion."""

from __future__ import annotations

import numpy as np
import pytest

from warp_physdiff.body.spec import default_body
from warp_physdiff.metrics.physics import FOOT_BODIES, PhysicsMetricsConfig, body_lowest_points, physics_metrics_arrays
from warp_physdiff.metrics.skate_sources import (SkateSourcesConfig, foot_contact_points, skate_sources,
                                                 skate_sources_arrays)
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion

FPS = 30.0
T = 12
BODY = default_body()


def _rest(T: int, lowest: float):
    """(T, 24, 3) joints and (T, 24, 4) orientations of the rest pose with the feet's lowest point at ``lowest``."""
    m = Motion(FPS, np.zeros((T, 3)), np.tile([1.0, 0, 0, 0], (T, 24, 1)), BODY.offsets)
    j, q = m.joints.copy(), m.global_quat.copy()
    low = body_lowest_points(j[0], q[0], BODY)[list(FOOT_BODIES)].min()
    j[..., 2] += lowest - low
    return j, q


def _check_sum(j, q, s):
    """touching summed over the feet is the metric's skate_touching; the kinds add up to it."""
    pm = physics_metrics_arrays(j[None], q[None], FPS, BODY, PhysicsMetricsConfig(fps=FPS))
    assert s.touching.sum() == pytest.approx(pm.skate_touching[0], abs=1e-9)
    np.testing.assert_allclose(s.sliding + s.rolling + s.chatter + s.hover, s.touching, atol=1e-12)


def test_planted_foot_sliding_at_known_speed():
    v = 0.3  # m/s
    j, q = _rest(T, -0.001)
    j[..., 0] += v * np.arange(T)[:, None] / FPS
    s = skate_sources_arrays(j, q, FPS, BODY)
    _check_sum(j, q, s)
    # all four foot bodies touch: each gives a quarter of the displacement per frame pair
    assert s.touching.sum() == pytest.approx(1000 * v / FPS, rel=1e-9)
    np.testing.assert_allclose(s.sliding, s.touching)
    assert s.rolling.sum() == 0 and s.chatter.sum() == 0 and s.hover.sum() == 0
    assert s.bounces.sum() == 0
    np.testing.assert_allclose(s.mean_slip_speed(), v, rtol=1e-9)
    np.testing.assert_allclose(s.slipping_share(), 1.0)
    np.testing.assert_allclose(s.contact_share, 1.0)


def test_foot_rolling_over_its_toe_is_rolling():
    j, q = _rest(T, -0.001)
    L_ANKLE, L_TOE = FOOT_BODIES[0], FOOT_BODIES[1]
    pts, rad = foot_contact_points(BODY)[1]
    # the toe box's front bottom edge (its two front lower corners), in the world
    pw = j[0, L_TOE] + rot.quat_rotate(np.broadcast_to(q[0, L_TOE], (len(pts), 4)), pts)
    front = pw[np.isclose(pw[:, 0], pw[:, 0].max()) & np.isclose(pw[:, 2], pw[:, 2].min())]
    assert len(front) == 2
    pivot = front.mean(0)
    for t in range(T):
        r = rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.02 * t)  # heel up
        for b in (L_ANKLE, L_TOE):
            j[t, b] = pivot + rot.quat_rotate(r, j[0, b] - pivot)
            q[t, b] = rot.quat_mul(r, q[0, b])
    s = skate_sources_arrays(j, q, FPS, BODY)
    _check_sum(j, q, s)
    assert s.touching[0, 1] > 0.05  # the toe joint moves while its box touches
    assert s.rolling[0, 1] == pytest.approx(s.touching[0, 1])
    assert s.sliding[0, 1] == 0 and s.chatter[0, 1] == 0
    assert s.slipping_share()[1] == 0  # the pivot edge's corners stay put
    assert s.touching[0, 2:].sum() == 0  # the right foot stays put
    # the same foot translated instead slides
    j2, q2 = _rest(T, -0.001)
    j2[:, [L_ANKLE, L_TOE], 0] += 0.2 * np.arange(T)[:, None] / FPS
    s2 = skate_sources_arrays(j2, q2, FPS, BODY)
    assert s2.sliding[0, 1] > 0 and s2.rolling[0, 1] == 0


def test_hovering_is_not_counted_and_low_hover_is_hover():
    v = 0.3
    for lowest, kind in ((0.015, None), (0.003, "hover")):
        j, q = _rest(T, lowest)
        j[..., 0] += v * np.arange(T)[:, None] / FPS
        s = skate_sources_arrays(j, q, FPS, BODY)
        _check_sum(j, q, s)
        assert s.sliding.sum() == 0 and s.rolling.sum() == 0
        np.testing.assert_allclose(s.contact_share, 0.0)
        if kind is None:  # in the metric's 2 cm Skate, but not touching: no part of the split
            assert s.touching.sum() == 0 and s.hover.sum() == 0
        else:
            assert s.hover.sum() == pytest.approx(1000 * v / FPS)
        assert s.chatter.sum() == 0
    # geometric contact (kinematic motions): the 3 mm foot counts as in contact, so it slides
    s = skate_sources_arrays(j, q, FPS, BODY, SkateSourcesConfig(point_contact_height=0.005))
    assert s.sliding.sum() == pytest.approx(1000 * v / FPS) and s.hover.sum() == 0


def test_bouncing_foot_is_chatter():
    j, q = _rest(T, -0.001)
    j[1::2, :, 2] += 0.004  # up 4 mm every other frame: still touching by the 5 mm rule
    s = skate_sources_arrays(j, q, FPS, BODY)
    assert s.touching.sum() == 0  # no horizontal motion: nothing to count yet
    j[..., 0] += 0.1 * np.arange(T)[:, None] / FPS
    s = skate_sources_arrays(j, q, FPS, BODY)
    _check_sum(j, q, s)
    assert s.chatter.sum() == pytest.approx(s.touching.sum()) and s.touching.sum() > 0
    np.testing.assert_allclose(s.contact_share, 0.5)
    # out of contact in frames 1, 3, ..., 11: the last run touches the clip's end
    np.testing.assert_allclose(s.bounces, 5)
    np.testing.assert_allclose(s.bounce_rate(), 5 / (T / FPS))
    s = skate_sources_arrays(j, q, FPS, BODY, SkateSourcesConfig(max_bounce_s=0.01))
    assert s.bounces.sum() == 0  # 1-frame runs (33 ms) are longer than 10 ms


def test_motion_api_and_bad_input():
    j, q = _rest(T, -0.001)
    m = Motion(FPS, j[:, 0], np.tile([1.0, 0, 0, 0], (T, 24, 1)), BODY.offsets)
    s = skate_sources([m, m], fps=20.0)
    assert s.touching.shape == (2, 4) and s.fps == 20.0
    with pytest.raises(ValueError, match="fps"):
        skate_sources_arrays(j, q, 0.0)
    with pytest.raises(ValueError, match="joints"):
        skate_sources_arrays(j[:, :5], q[:, :5], FPS)
    with pytest.raises(ValueError, match="fixed_speed"):
        skate_sources_arrays(j, q, FPS, config=SkateSourcesConfig(fixed_speed=-1.0))
