"""benchmarks/projection_footprint.py's arithmetic: feature-group differences and heights, on synthetic data."""

from __future__ import annotations

import sys

import numpy as np
from conftest import REPO

from warp_physdiff.motion import humanml3d
from warp_physdiff.motion.motion import Motion

sys.path.insert(0, str(REPO / "benchmarks"))


def test_group_differences_are_in_units_of_each_channels_std_and_skip_constant_channels():
    from projection_footprint import group_differences

    rng = np.random.default_rng(0)
    real = rng.normal(size=(500, humanml3d.FEATURE_DIM)) * np.linspace(0.1, 3.0, humanml3d.FEATURE_DIM)
    real[:, 5] = 1.25  # a constant channel (inside "ric"): left out, not divided by 0
    other = real.copy()
    sl = humanml3d.FEATURE_SLICES["local_vel"]
    other[:, sl] += 0.5 * real[:, sl].std(0)  # half a standard deviation in every local_vel channel
    other[:, 5] += 7.0
    d = group_differences(real, other)
    assert set(d) == set(humanml3d.FEATURE_SLICES)
    np.testing.assert_allclose(d["local_vel"], 0.5, rtol=1e-12)
    assert d["ric"] == 0.0 and d["rot6d"] == 0.0


def test_heights_are_world_z_of_pelvis_lowest_foot_and_clip_floor():
    from projection_footprint import heights

    offsets = np.zeros((24, 3))
    offsets[1:, 2] = -0.1  # every joint 10 cm below its parent: joint k of a chain at depth d is d * 10 cm down
    T = 4
    root = np.zeros((T, 3))
    root[:, 2] = [1.0, 1.1, 1.2, 1.3]
    quat = np.zeros((T, 24, 4))
    quat[..., 0] = 1.0
    m = Motion(20.0, root, quat, offsets)
    h = heights([m], [3])
    np.testing.assert_allclose(h["pelvis"], [1.0, 1.1, 1.2])
    # SMPL: ankles (7, 8) are depth 3, feet (10, 11) depth 4 below the pelvis
    np.testing.assert_allclose(h["lowest foot"], [0.6, 0.7, 0.8])
    # the floor is the lowest of the first 22 joints over the clip's frames: here the wrists
    # (pelvis -> spine1..3 -> collar -> shoulder -> elbow -> wrist, depth 7) in the first frame
    np.testing.assert_allclose(h["floor"], [0.3])
