"""benchmarks/residual_wrench_use.py's split of a clip's residual forces by contact state."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

sys.path.insert(0, str(REPO / "benchmarks"))


def test_steps_are_split_by_the_lowest_point_at_their_end_and_row_zero_is_left_out():
    from residual_wrench_use import wrench_by_contact

    lowest = np.array([0.5, 0.01, 0.02, 0.03, 0.0])
    w = np.zeros((5, 6))
    w[:, 2] = [999.0, -100.0, -50.0, 40.0, -10.0]
    w[:, 0], w[:, 1] = [999.0, 3.0, 0.0, 6.0, 0.0], [999.0, 4.0, 0.0, 8.0, 1.0]
    w[:, 5] = 7.0  # torques are not forces
    r = wrench_by_contact(lowest, w, 0.02)
    np.testing.assert_array_equal(r["contact_fz"], [-100.0, -50.0, -10.0])  # 0.02 counts as contact
    np.testing.assert_array_equal(r["air_fz"], [40.0])
    np.testing.assert_allclose(r["contact_fxy"], [5.0, 0.0, 1.0])
    np.testing.assert_allclose(r["air_fxy"], [10.0])


def test_bad_shapes_and_thresholds_name_the_field():
    from residual_wrench_use import wrench_by_contact

    with pytest.raises(ValueError, match="lowest, wrench"):
        wrench_by_contact(np.zeros(4), np.zeros((4, 3)), 0.02)
    with pytest.raises(ValueError, match="contact_height"):
        wrench_by_contact(np.zeros(4), np.zeros((4, 6)), -1.0)
