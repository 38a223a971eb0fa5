"""BVH reader / writer (warp_physdiff.motion.bvh) on small hand-written files."""

import numpy as np
import pytest

from warp_physdiff.motion import bvh

# root: 6 channels (Z Y X rotation order); a: rotations X Y Z; b: a position channel on a
# non-root joint (Yposition replaces OFFSET y) then Z X Y rotations; b ends in an End Site.
TEXT = """HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT a
  {
    OFFSET 1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT b
    {
      OFFSET 0 2 0
      CHANNELS 4 Yposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 3
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.05
0 0 0 0 0 0 0 0 0 5 0 0 0
10 20 30 90 0 0 0 0 90 7 0 0 0
0 0 0 0 0 0 90 0 90 7 0 0 0
"""


def test_hand_computed_forward_kinematics():
    b = bvh.parse_bvh(TEXT)
    assert b.names == ["root", "a", "b"] and b.parents == [-1, 0, 1]
    assert b.num_frames == 3 and abs(b.fps - 20.0) < 1e-12
    assert b.end_sites[2] is not None and b.end_sites[0] is None
    pos, R = b.forward_kinematics()
    # frame 0: b's OFFSET y replaced by its Yposition channel (5)
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [1, 0, 0], [1, 5, 0]], atol=1e-12)
    # frame 1: root at (10, 20, 30) turned 90 deg about Z; a adds another 90 about Z
    np.testing.assert_allclose(pos[1], [[10, 20, 30], [10, 21, 30], [10, 14, 30]], atol=1e-9)
    # frame 2: a = Rx(90) Rz(90) (intrinsic X then Z): (0, 7, 0) -> Rz -> (-7, 0, 0) -> Rx -> (-7, 0, 0)
    np.testing.assert_allclose(pos[2], [[0, 0, 0], [1, 0, 0], [-6, 0, 0]], atol=1e-9)
    # and the orientation of a in frame 2 maps its local Z axis to world -Y (Rx Rz (0,0,1) = (0,-1,0))
    np.testing.assert_allclose(R[2, 1] @ [0, 0, 1], [0, -1, 0], atol=1e-12)


def test_units_and_up_axis():
    b = bvh.parse_bvh(TEXT)
    pos, _ = b.forward_kinematics()
    zpos, zR = b.world_joints(scale=0.01, up="y")
    np.testing.assert_allclose(zpos, 0.01 * pos[..., [2, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(zR), 1.0, atol=1e-9)
    zz, _ = b.world_joints(scale=2.0, up="z")
    np.testing.assert_allclose(zz, 2 * pos)
    with pytest.raises(ValueError, match="up"):
        b.world_joints(up="x")
    with pytest.raises(ValueError, match="scale"):
        b.world_joints(scale=-1)


def test_round_trip(tmp_path):
    b = bvh.parse_bvh(TEXT)
    p = bvh.write_bvh(b, tmp_path / "x.bvh")
    c = bvh.read_bvh(p)
    assert c.names == b.names and c.parents == b.parents and c.channels == b.channels
    np.testing.assert_allclose(c.offsets, b.offsets)
    np.testing.assert_allclose(c.values, b.values, atol=1e-6)
    np.testing.assert_allclose(c.end_sites[2], b.end_sites[2])
    assert abs(c.frame_time - b.frame_time) < 1e-9
    np.testing.assert_allclose(c.forward_kinematics()[0], b.forward_kinematics()[0], atol=1e-6)


def test_round_trip_fixture(tmp_path, test_data):
    b = bvh.read_bvh(test_data / "bandai-namco" / "dataset-2_walk_normal_001_cut.bvh")
    assert b.num_frames == 45 and len(b.names) == 22
    c = bvh.read_bvh(bvh.write_bvh(b, tmp_path / "y.bvh"))
    np.testing.assert_allclose(c.forward_kinematics()[0], b.forward_kinematics()[0], atol=1e-4)


@pytest.mark.parametrize(
    "edit, line, message",
    [
        (lambda t: t.replace("0 0 0 0 0 0 90 0 90 7 0 0 0\n", ""), 26, "truncated motion block"),
        (lambda t: t.replace("10 20 30 90 0 0 0 0 90 7 0 0 0", "10 20 30 90 0 0 0 0 90 7 0 0"), 25,
         "channel count mismatch"),
        (lambda t: t.replace("    OFFSET 1 0 0", "    OFSET 1 0 0"), 8, "unknown keyword 'OFSET'"),
        (lambda t: t.replace("10 20 30 90", "10 abc 30 90"), 25, "expected a number, got 'abc'"),
        (lambda t: t.replace("OFFSET 0 2 0", "OFFSET 0 x 0"), 12, "expected a number"),
        (lambda t: t.replace("Yposition Zrotation", "Yposition Wrotation"), 13, "unknown channel"),
        (lambda t: t.replace("Frames: 3", "Frames: three"), 22, "integer frame count"),
        (lambda t: t.replace("10 20 30 90", "10 nan 30 90"), 25, "non-finite"),
    ],
)
def test_malformed_files_name_the_line(edit, line, message):
    with pytest.raises(ValueError) as exc:
        bvh.parse_bvh(edit(TEXT), "f.bvh")
    assert f"f.bvh:{line}:" in str(exc.value)
    assert message in str(exc.value)


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="path"):
        bvh.read_bvh("/nonexistent/file.bvh")


@pytest.mark.parametrize("up, units", [("z", 1.0), ("y", 100.0)])
def test_motion_export_round_trip(tmp_path, up, units):
    from warp_physdiff.body import skeleton
    from warp_physdiff.motion import rotations as rot
    from warp_physdiff.motion.motion import Motion

    rng = np.random.default_rng(0)
    T = 12
    m = Motion(30.0, rng.normal(size=(T, 3)), rot.quat_from_rotvec(rng.normal(scale=0.6, size=(T, 24, 3))))
    b = bvh.motion_to_bvh(m, units_per_metre=units, up=up)
    c = bvh.read_bvh(bvh.write_bvh(b, tmp_path / "m.bvh"))
    assert c.names == [skeleton.SMPL_JOINT_NAMES[i] for i in skeleton.DFS_TO_SMPL]
    assert abs(c.fps - 30.0) < 1e-5
    pos, _ = c.world_joints(scale=1.0 / units, up=up)
    np.testing.assert_allclose(pos, m.joints[:, skeleton.DFS_TO_SMPL], atol=2e-5)
