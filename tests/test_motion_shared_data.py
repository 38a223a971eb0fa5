"""The real archives in ../shared/data (skipped without them): every DeepMimic clip and a sample
of Bandai-Namco clips read and retarget within the measured error bounds."""

import tarfile

import numpy as np
import pytest

from warp_physdiff.motion import bvh, deepmimic as dm, retarget as rt

pytestmark = pytest.mark.shared_data
LEGS = ["L_Hip", "R_Hip", "L_Knee", "R_Knee", "L_Ankle", "R_Ankle"]


def test_deepmimic_archive(shared_dir, tmp_path):
    with tarfile.open(shared_dir / "data" / "deepmimic-mocap.tar.xz") as tf:
        tf.extractall(tmp_path, filter="data")
    root = next(tmp_path.rglob("humanoid3d_character.txt")).parent
    ch = dm.read_character(root / "humanoid3d_character.txt")
    clips = sorted(p for p in root.glob("humanoid3d_*.txt") if "character" not in p.name)
    assert len(clips) == 20
    for p in clips:
        c = dm.read_clip(p, ch).resampled(30.0)
        pos, R = c.world_joints()
        res = rt.retarget(pos, R, ch.names, 30.0, rt.DEEPMIMIC_MAP)
        err = dict(zip(res.mapped, res.joint_error.mean(0)))
        # measured over the 20 clips: hips 15 mm, knees <= 14 mm, ankles <= 11 mm on average
        assert max(err[j] for j in LEGS) < 0.04, p.name
        assert np.isfinite(res.motion.joint_quat).all()


def test_bandai_archive_sample(shared_dir, tmp_path):
    with tarfile.open(shared_dir / "data" / "bandai-namco-mocap.tar.xz") as tf:
        members = [m for m in tf.getmembers() if m.name.endswith(".bvh")]
        assert len(members) == 874  # 174 of dataset-1, 700 of dataset-2
        sample = members[:: len(members) // 6][:6]
        tf.extractall(tmp_path, members=sample, filter="data")
    for m in sample:
        b = bvh.read_bvh(tmp_path / m.name)
        pos, R = b.world_joints(0.01, "y")
        res = rt.retarget(pos, R, b.names, b.fps, rt.BANDAI_MAP)
        err = dict(zip(res.mapped, res.joint_error.mean(0)))
        assert max(err[j] for j in LEGS) < 0.02, m.name  # measured corpus mean 8-11 mm
