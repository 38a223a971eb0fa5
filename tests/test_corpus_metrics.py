"""The corpus ground diagnostic of benchmarks/corpus_metrics.py on motions of known support."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion.retarget import lowest_point

sys.path.insert(0, str(REPO / "benchmarks"))

BODY = default_body()


def _rest(T: int, root_quat=(1.0, 0.0, 0.0, 0.0)) -> Motion:
    """T frames of the rest pose under ``root_quat``, moved so the lowest point is at z = 0."""
    q = np.tile([1.0, 0, 0, 0], (T, 24, 1))
    q[:, 0] = root_quat
    m = Motion(30.0, np.zeros((T, 3)), q, BODY.offsets)
    root = m.root_pos.copy()
    root[:, 2] -= lowest_point(m).min()
    return Motion(30.0, root, q, BODY.offsets)


def test_standing_clip_is_grounded_by_its_feet():
    from corpus_metrics import ground_sources

    g = ground_sources(_rest(20))
    assert g["setter"] == "feet"
    assert g["feet_median"] == pytest.approx(0.0, abs=1e-9) and g["hands_median"] > 0.5


def test_hand_support_sets_the_ground_and_the_feet_float():
    """A clip whose lowest frames (20%, above the 10th percentile) are on one hand (the T-pose
    rolled 90 degrees about the forward axis: one arm points down) is grounded by the hands,
    while its standing frames keep their feet at their own height."""
    from corpus_metrics import ground_sources

    T = 20
    stand = _rest(T)
    pitched = _rest(T, rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2))
    root = stand.root_pos.copy()
    q = stand.joint_quat.copy()
    k = 4  # 20% of the frames: above the 10th percentile
    root[:k], q[:k] = pitched.root_pos[:k] - [0, 0, 0.05], pitched.joint_quat[:k]
    g = ground_sources(Motion(30.0, root, q, BODY.offsets))
    low_hand_frames = lowest_point(Motion(30.0, root[:k], q[:k], BODY.offsets))
    assert g["setter"] == "hands" and low_hand_frames.max() < 0.0
    assert g["feet_median"] == pytest.approx(0.0, abs=1e-9)


def _hand_clip(T: int = 20) -> Motion:
    stand = _rest(T)
    rolled = _rest(T, rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2))
    root, q = stand.root_pos.copy(), stand.joint_quat.copy()
    root[:4], q[:4] = rolled.root_pos[:4] - [0, 0, 0.05], rolled.joint_quat[:4]
    return Motion(30.0, root, q, BODY.offsets)


def test_ground_by_clip_counts_and_tables_a_corpus(tmp_path, capsys):
    import json

    from corpus_metrics import main

    (tmp_path / "motions").mkdir()
    clips = []
    for cid, src, m in (("dm_stand", "deepmimic", _rest(20)), ("dm_hands", "deepmimic", _hand_clip()),
                        ("bn_stand", "bandai-namco-2", _rest(20))):
        m.save(tmp_path / "motions" / f"{cid}.npz")
        clips.append({"id": cid, "source": src, "split": "train", "mirrored": False, "motion": f"motions/{cid}.npz"})
    (tmp_path / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    assert main(["--corpus", str(tmp_path), "--ground-by-clip", "deepmimic"]) == 0
    out = capsys.readouterr().out
    assert "deepmimic: 2 unmirrored clips; ground set by the feet in 1, the hands in 1, other bodies in 0" in out
    assert "| dm_hands | train | hands |" in out and "| dm_stand | train | feet |" in out and "bn_stand |" not in out
    assert main(["--corpus", str(tmp_path), "--ground-by-clip", "bandai"]) == 0
    assert "bandai: 1 unmirrored clips; ground set by the feet in 1" in capsys.readouterr().out
    assert main(["--corpus", str(tmp_path), "--ground-by-clip", "cmu"]) == 2
