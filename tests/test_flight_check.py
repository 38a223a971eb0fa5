"""benchmarks/flight_check.py: the pelvis's departure from a free fall over airborne runs."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

sys.path.insert(0, str(REPO / "benchmarks"))


def _jump(T=30, a=10, b=20, fps=20.0):
    """Lowest point and pelvis height of a standing body that jumps over frames [a, b) (off the
    ground at frame a - 1, back on it at frame b)."""
    v0 = 9.81 * (b - a + 1) / fps / 2.0
    t = (np.arange(T) - (a - 1)) / fps
    rise = np.clip(v0 * t - 0.5 * 9.81 * t * t, 0.0, None)
    rise[: a] = 0.0
    rise[b:] = 0.0
    lowest = rise.copy()
    lowest[a:b] = np.maximum(lowest[a:b], 0.03)
    return lowest, 0.95 + rise


def test_a_ballistic_flight_departs_from_free_fall_by_nothing_and_a_push_in_mid_air_is_measured():
    from flight_check import flight_excess

    low, z = _jump()
    assert flight_excess(low, z, 20.0) == pytest.approx(0.0, abs=1e-9)
    z2 = z.copy()
    z2[15:20] += 0.1  # 0.1 m up in one frame, with nothing under the body
    assert flight_excess(low, z2, 20.0) == pytest.approx(0.1 * 20.0 ** 2, abs=1e-6)  # 40 m/s^2 off gravity


def test_runs_at_the_ends_or_shorter_than_three_frames_do_not_count():
    from flight_check import flight_excess

    low, z = _jump(T=20, a=10, b=20)  # still airborne at the last frame: landing not seen
    z[15:] += 0.2
    assert flight_excess(low, z, 20.0) == 0.0
    low2 = np.zeros(20)
    low2[8:10] = 0.05  # two airborne frames only
    assert flight_excess(low2, np.full(20, 0.9), 20.0) == 0.0


def test_bad_input_names_the_field():
    from flight_check import flight_excess

    with pytest.raises(ValueError, match="lowest, pelvis_z: expected two"):
        flight_excess(np.zeros(5), np.zeros(4), 20.0)
    with pytest.raises(ValueError, match="fps: expected a positive frame rate"):
        flight_excess(np.zeros(5), np.zeros(5), 0.0)
