"""Rotation conventions against scipy (x-y-z-w) in float64, numpy and torch."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation as R

from warp_physdiff.motion import rotations as rot

RNG = np.random.default_rng(0)
Q = rot.quat_normalize(RNG.normal(size=(64, 4)))
V = RNG.normal(size=(64, 3))


def _sp(q):
    return R.from_quat(rot.wxyz_to_xyzw(q))


@pytest.mark.parametrize("lib", ["numpy", "torch"])
def test_matches_scipy(lib):
    conv = (lambda a: torch.as_tensor(a)) if lib == "torch" else (lambda a: a)
    back = (lambda a: a.numpy()) if lib == "torch" else (lambda a: a)
    q, v = conv(Q), conv(V)
    np.testing.assert_allclose(back(rot.quat_rotate(q, v)), _sp(Q).apply(V), atol=1e-12)
    np.testing.assert_allclose(back(rot.quat_rotate_inv(q, v)), _sp(Q).inv().apply(V), atol=1e-12)
    np.testing.assert_allclose(back(rot.quat_to_matrix(q)), _sp(Q).as_matrix(), atol=1e-12)
    prod = back(rot.quat_mul(q, conv(Q[::-1].copy())))
    ref = (_sp(Q) * _sp(Q[::-1])).as_quat()
    np.testing.assert_allclose(np.abs((rot.wxyz_to_xyzw(prod) * ref).sum(-1)), 1.0, atol=1e-12)
    rv = back(rot.quat_to_rotvec(q))
    np.testing.assert_allclose(rv, _sp(Q).as_rotvec(), atol=1e-10)
    q2 = back(rot.quat_from_rotvec(conv(rv)))
    np.testing.assert_allclose(np.abs((q2 * Q).sum(-1)), 1.0, atol=1e-12)
    m = back(rot.quat_to_matrix(q))
    q3 = back(rot.matrix_to_quat(conv(m)))
    np.testing.assert_allclose(np.abs((q3 * Q).sum(-1)), 1.0, atol=1e-12)
    assert np.all(q3[:, 0] >= 0)
    np.testing.assert_allclose(back(rot.sixd_to_matrix(rot.matrix_to_6d(conv(m)))), m, atol=1e-12)
    np.testing.assert_allclose(back(rot.quat_angle(q)), np.linalg.norm(_sp(Q).as_rotvec(), axis=-1), atol=1e-10)


def test_small_angles_and_slerp():
    tiny = np.array([[1e-10, -2e-10, 3e-11], [0.0, 0.0, 0.0]])
    q = rot.quat_from_rotvec(tiny)
    np.testing.assert_allclose(rot.quat_to_rotvec(q), tiny, atol=1e-15)
    a, b = Q[:8], Q[8:16]
    rel = (R.from_quat(rot.wxyz_to_xyzw(a)).inv() * R.from_quat(rot.wxyz_to_xyzw(b))).as_rotvec()
    for t in (0.0, 0.3, 1.0):
        s = rot.quat_slerp(a, b, t)
        # slerp(t) = a exp(t log(a^-1 b))
        ref = (R.from_quat(rot.wxyz_to_xyzw(a)) * R.from_rotvec(t * rel)).as_quat()
        np.testing.assert_allclose(np.abs((rot.wxyz_to_xyzw(s) * ref).sum(-1)), 1.0, atol=1e-10)


def test_heading():
    yaw = np.linspace(-3.0, 3.0, 7)
    q = rot.xyzw_to_wxyz(R.from_euler("ZYX", np.stack([yaw, 0.3 * np.ones(7), -0.2 * np.ones(7)], -1)).as_quat())
    np.testing.assert_allclose(rot.quat_yaw(q), yaw, atol=1e-12)
    h = rot.quat_heading(q)
    np.testing.assert_allclose(rot.quat_yaw(h), yaw, atol=1e-12)
