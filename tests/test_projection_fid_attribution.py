"""benchmarks/projection_fid_attribution.py's hybrids: one feature group taken from the paired set."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

from warp_physdiff.motion import humanml3d

sys.path.insert(0, str(REPO / "benchmarks"))


def test_swap_takes_exactly_the_group_columns_from_the_other_set_and_copies():
    from projection_fid_attribution import swap

    rng = np.random.default_rng(0)
    a = [rng.normal(size=(n, humanml3d.FEATURE_DIM)).astype(np.float32) for n in (5, 9)]
    b = [rng.normal(size=x.shape).astype(np.float32) for x in a]
    a0 = [x.copy() for x in a]
    for name, sl in humanml3d.FEATURE_SLICES.items():
        out = swap(a, b, sl)
        for o, x, y in zip(out, a, b):
            np.testing.assert_array_equal(o[:, sl], y[:, sl])
            rest = np.ones(humanml3d.FEATURE_DIM, bool)
            rest[sl] = False
            np.testing.assert_array_equal(o[:, rest], x[:, rest])
    for x, x0 in zip(a, a0):  # the inputs are left as they were
        np.testing.assert_array_equal(x, x0)


def test_swap_refuses_motions_that_are_not_paired_frame_for_frame():
    from projection_fid_attribution import swap

    a = [np.zeros((5, humanml3d.FEATURE_DIM), np.float32)]
    b = [np.zeros((6, humanml3d.FEATURE_DIM), np.float32)]
    with pytest.raises(ValueError, match="equal frame counts"):
        swap(a, b, humanml3d.FEATURE_SLICES["rot6d"])


def test_yaw_rate_statistics_split_the_first_frame_from_the_rest():
    from projection_fid_attribution import yaw_rate_statistics

    col = humanml3d.FEATURE_SLICES["root_rot_vel"].start
    a = np.zeros((4, humanml3d.FEATURE_DIM), np.float32)
    b = np.zeros((3, humanml3d.FEATURE_DIM), np.float32)
    a[:, col] = [0.5, 1.0, 3.0, 1.0]  # frames 1..: mean 5/3
    b[:, col] = [-0.1, 2.0, 2.0]      # frames 1..: constant
    first, rest = yaw_rate_statistics([a, b])
    assert first == pytest.approx(0.3)
    dev = np.array([1.0, 3.0, 1.0]) - 5.0 / 3.0
    assert rest == pytest.approx(np.concatenate([dev, [0.0, 0.0]]).std(), rel=1e-6)
