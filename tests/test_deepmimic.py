"""DeepMimic character and clip reader (warp_physdiff.motion.deepmimic)."""

import json

import numpy as np
import pytest

from warp_physdiff.motion import deepmimic as dm
from warp_physdiff.motion import rotations as rot


@pytest.fixture()
def character(test_data):
    return dm.read_character(test_data / "deepmimic" / "humanoid3d_character.txt")


def test_character(character):
    assert character.names[:4] == ["root", "chest", "neck", "right_hip"]
    assert character.types[character.names.index("right_knee")] == "revolute"
    assert character.types[character.names.index("left_wrist")] == "fixed"
    assert character.frame_size == 44


def test_walk_clip_world_frame(character, test_data):
    clip = dm.read_clip(test_data / "deepmimic" / "humanoid3d_walk.txt", character)
    assert clip.loop and clip.local_quat.shape == (39, 15, 4)
    pos, R = clip.world_joints()
    n = {k: i for i, k in enumerate(character.names)}
    # Z up: the neck is above the root; the right hip is on the right (-Y) in the root's frame
    assert np.all(pos[:, n["neck"], 2] > pos[:, n["root"], 2] + 0.3)
    rel = np.einsum("tba,tb->ta", R[:, n["root"]], pos[:, n["right_hip"]] - pos[:, n["root"]])
    np.testing.assert_allclose(rel, np.broadcast_to([0, -0.084887, 0], rel.shape), atol=1e-9)
    # the walk moves forward along +X of DeepMimic's frame (kept as +X)
    assert pos[-1, 0, 0] - pos[0, 0, 0] > 0.5
    # fixed wrists sit at the end of the forearm, revolute knees bend about the body's Z (DeepMimic)
    np.testing.assert_allclose(np.linalg.norm(pos[:, n["right_wrist"]] - pos[:, n["right_elbow"]], axis=-1),
                               0.258947, atol=1e-9)


def _write_clip(path, frames, loop="none"):
    path.write_text(json.dumps({"Loop": loop, "Frames": frames}))
    return path


def test_uneven_frame_durations_resample_by_time(character, test_data, tmp_path):
    src = json.loads((test_data / "deepmimic" / "humanoid3d_walk.txt").read_text())["Frames"]
    frames = [list(f) for f in src[:3]]
    frames[0][0], frames[1][0], frames[2][0] = 0.1, 0.2, 0.0  # frames at t = 0, 0.1, 0.3
    clip = dm.read_clip(_write_clip(tmp_path / "c.txt", frames), character)
    np.testing.assert_allclose(clip.times, [0.0, 0.1, 0.3])
    r = clip.resampled(10.0)
    np.testing.assert_allclose(r.times, [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_array_equal(r.root_pos[1], clip.root_pos[1])
    np.testing.assert_allclose(r.root_pos[2], 0.5 * (clip.root_pos[1] + clip.root_pos[2]))
    mid = rot.quat_slerp(clip.local_quat[1], clip.local_quat[2], 0.5)
    np.testing.assert_allclose(np.abs((r.local_quat[2] * mid).sum(-1)), 1.0, atol=1e-12)


def test_bad_clips(character, tmp_path):
    good = [[0.1] + [0.0] * 3 + [1.0, 0, 0, 0] + ([1.0, 0, 0, 0] * 2 + [1.0, 0, 0, 0, 0.0, 1.0, 0, 0, 0]
                                                  + [1.0, 0, 0, 0, 0.0]) * 1]
    assert len(good[0]) != character.frame_size  # deliberately short
    with pytest.raises(ValueError, match="frame 0 has .* numbers; the character needs 44"):
        dm.read_clip(_write_clip(tmp_path / "a.txt", good), character)
    with pytest.raises(ValueError, match="Loop"):
        dm.read_clip(_write_clip(tmp_path / "b.txt", [[0.0] * 44], loop="forever"), character)
    f = [[0.1] * 44, [0.0] * 44]
    f[1][5] = float("nan")
    (tmp_path / "c.txt").write_text(json.dumps({"Loop": "none", "Frames": f}).replace("NaN", "NaN"))
    with pytest.raises(ValueError, match="frame 1"):
        dm.read_clip(tmp_path / "c.txt", character)
    with pytest.raises(ValueError, match="not JSON"):
        (tmp_path / "d.txt").write_text("{")
        dm.read_clip(tmp_path / "d.txt", character)
