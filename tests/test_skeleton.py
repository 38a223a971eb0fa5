"""The skeleton definition: orders, symmetry, masses."""

import numpy as np
import pytest

from warp_physdiff.body import skeleton as sk
from warp_physdiff.body.spec import BodyParams, build_body, default_body


def test_orders_are_inverse_permutations():
    assert np.array_equal(sk.SMPL_TO_DFS[sk.DFS_TO_SMPL], np.arange(24))
    for k, p in enumerate(sk.DFS_PARENTS):
        assert p < k
    assert sk.DFS_JOINT_NAMES[:5] == ("Pelvis", "L_Hip", "L_Knee", "L_Ankle", "L_Foot")


def test_frame_conversion_is_a_rotation():
    basis = np.eye(3)
    m = sk.yup_to_zup(basis)  # rows are images of x, y, z
    assert np.isclose(np.linalg.det(m), 1.0)
    np.testing.assert_array_equal(sk.zup_to_yup(sk.yup_to_zup(basis)), basis)
    # SMPL's up (y) is our Z, its forward (z) our X, its left (x) our Y
    np.testing.assert_array_equal(sk.yup_to_zup([0, 1, 0]), [0, 0, 1])
    np.testing.assert_array_equal(sk.yup_to_zup([0, 0, 1]), [1, 0, 0])


def test_rest_offsets_symmetric():
    off = sk.REST_OFFSETS
    np.testing.assert_allclose(off[sk.MIRROR_SMPL], sk.mirror_vectors(off), atol=1e-12)
    pos = sk.rest_joint_positions()
    assert pos[sk.SMPL_JOINT_NAMES.index("L_Hip"), 1] > 0  # left is +Y
    assert pos[sk.SMPL_JOINT_NAMES.index("Head"), 2] > 0.5


def test_default_mass_close_to_reference():
    body = default_body()
    assert abs(body.total_mass - 72.0) / 72.0 < 0.1
    np.testing.assert_allclose(body.mass[sk.MIRROR_SMPL], body.mass)
    assert np.all(np.linalg.eigvalsh(body.inertia) > 0)


def test_scale_and_bad_params():
    big = build_body(BodyParams(scale=1.1))
    np.testing.assert_allclose(big.total_mass, default_body().total_mass * 1.1**3, rtol=1e-9)
    long = build_body(BodyParams(segment_scale={"L_Knee": 1.2}))
    i = sk.SMPL_JOINT_NAMES.index("L_Knee")
    np.testing.assert_allclose(long.offsets[i], default_body().offsets[i] * 1.2)
    with pytest.raises(ValueError, match="scale"):
        build_body(BodyParams(scale=-1.0))
    with pytest.raises(ValueError, match="segment_scale"):
        build_body(BodyParams(segment_scale={"Knee": 1.1}))
