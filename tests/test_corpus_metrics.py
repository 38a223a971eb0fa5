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


def _hand_clip(T: int = 20) -> Motion:
    """The rest pose standing, but in its first 4 of 20 frames (above the 10th percentile) on one
    hand: the T-pose rolled 90 degrees about the forward axis (one arm points down), 5 cm lower."""
    stand = _rest(T)
    rolled = _rest(T, rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2))
    root, q = stand.root_pos.copy(), stand.joint_quat.copy()
    root[:4], q[:4] = rolled.root_pos[:4] - [0, 0, 0.05], rolled.joint_quat[:4]
    return Motion(30.0, root, q, BODY.offsets)


def test_standing_clip_is_grounded_by_its_feet():
    from corpus_metrics import ground_sources

    g = ground_sources(_rest(20))
    assert g["setter"] == "feet"
    assert g["feet_median"] == pytest.approx(0.0, abs=1e-9) and g["hands_median"] > 0.5


def test_hand_support_sets_the_ground_and_the_feet_float():
    """A clip whose lowest frames are on one hand is grounded by the hands, while its standing
    frames keep their feet at their own height."""
    from corpus_metrics import ground_sources

    m = _hand_clip()
    g = ground_sources(m)
    low_hand_frames = lowest_point(m)[:4]
    assert g["setter"] == "hands" and low_hand_frames.max() < 0.0
    assert g["feet_median"] == pytest.approx(0.0, abs=1e-9)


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
