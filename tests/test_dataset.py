"""The corpus builder (warp_physdiff.motion.dataset) and the prepare-data command."""

import json
import shutil
import tarfile

import numpy as np
import pytest

from warp_physdiff import cli
from warp_physdiff.motion import dataset as ds
from warp_physdiff.motion.motion import Motion


@pytest.fixture(scope="module")
def sources(tmp_path_factory, request):
    from conftest import TEST_DATA

    root = tmp_path_factory.mktemp("src")
    bvh_dir = root / "bvh"
    bvh_dir.mkdir()
    fixture = TEST_DATA / "bandai-namco" / "dataset-2_walk_normal_001_cut.bvh"
    # three takes of one pair and a dataset-1-style clip, all the same cut-down walk
    for name in ("dataset-2_wave-left-hand_normal_001", "dataset-2_wave-left-hand_normal_002",
                 "dataset-2_wave-left-hand_normal_003", "dataset-1_walk_happy_001"):
        shutil.copy(fixture, bvh_dir / f"{name}.bvh")
    archive = root / "deepmimic-mocap.tar.xz"
    with tarfile.open(archive, "w:xz") as tf:
        for f in ("humanoid3d_character.txt", "humanoid3d_walk.txt", "LICENSE"):
            tf.add(TEST_DATA / "deepmimic" / f, arcname=f"deepmimic/{f}")
    return bvh_dir, archive


def test_prepare_corpus(sources, tmp_path):
    bvh_dir, archive = sources
    out = ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "corpus"), bvh_dir=str(bvh_dir),
                                            deepmimic=str(archive), workers=1, progress=False))
    index = json.loads((out / "index.json").read_text())
    assert index["version"] == 1 and index["fps"] == 30 and isinstance(index["fps"], int)
    clips = {c["id"]: c for c in index["clips"]}
    assert len(clips) == 10
    assert set(index["contents"]) == {"wave-left-hand", "wave-right-hand", "walk"}
    c = clips["dataset-2_wave-left-hand_normal_001"]
    assert c["source"] == "bandai-namco-2" and c["style"] == "normal" and not c["mirrored"]
    assert len(c["captions"]) == 4 and all("left" in t for t in c["captions"])
    mc = clips["dataset-2_wave-left-hand_normal_001_mirror"]
    assert mc["mirrored"] and mc["mirror_of"] == c["id"] and mc["split"] == c["split"]
    assert mc["content"] == "wave-right-hand"
    assert [t.replace("right", "left") for t in mc["captions"]] == c["captions"]
    assert clips["deepmimic_walk"]["source"] == "deepmimic" and clips["deepmimic_walk"]["style"] is None
    for cl in clips.values():
        m = Motion.load(out / cl["motion"])
        assert m.fps == 30 and m.num_frames == cl["num_frames"]
        assert m.meta["content"] == cl["content"]
    # the cyclic DeepMimic walk is looped to the configured length
    assert clips["deepmimic_walk"]["num_frames"] >= 6 * 30
    # the 20 fps HumanML3D stage ran inside the build
    meta = json.loads((out / "features" / "meta.json").read_text())
    assert meta["fps"] == 20 and meta["dim"] == 263
    for cid, cl in clips.items():
        if cid not in meta.get("skipped", []):
            f = np.load(out / "features" / f"{cid}.npy")
            assert f.shape == ((cl["num_frames"] - 1) * 2 // 3, 263)  # (20 fps frames) - 1
    # a mirrored motion is the reflection of its source
    a = Motion.load(out / c["motion"])
    b = Motion.load(out / mc["motion"])
    from warp_physdiff.body import skeleton

    np.testing.assert_allclose(b.joints, skeleton.mirror_vectors(a.joints[:, skeleton.MIRROR_SMPL]), atol=1e-5)
    stats = (out / "stats.md").read_text()
    assert "| **all** | 10 |" in stats and "Retargeting error" in stats
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_failure_leaves_nothing(sources, tmp_path):
    bvh_dir, _ = sources
    bad = tmp_path / "bad"
    shutil.copytree(bvh_dir, bad)
    (bad / "dataset-2_walk_normal_009.bvh").write_text("HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n}\nMOTION\nFrames: 2\n")
    with pytest.raises(ValueError, match=r"dataset-2_walk_normal_009.bvh"):
        ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "out"), bvh_dir=str(bad), workers=1, progress=False))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def test_existing_output_needs_overwrite(tmp_path, sources):
    (tmp_path / "corpus").mkdir()
    with pytest.raises(ValueError, match="overwrite"):
        ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "corpus"), bvh_dir=str(sources[0])))


def test_ground_option_is_checked_and_reaches_the_retargeting(tmp_path, sources):
    with pytest.raises(ValueError, match="ground: expected 'clip' or 'feet', got 'hands'"):
        ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "c"), bvh_dir=str(sources[0]), ground="hands"))
    assert not (tmp_path / "c").exists()
    outs = {}
    for g in ("clip", "feet"):
        outs[g] = ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / g), bvh_dir=str(sources[0]), ground=g, workers=1,
                                                    limit=1, mirror=False, progress=False, features=False))
    a, b = (Motion.load(next((outs[g] / "motions").glob("*.npz"))) for g in ("clip", "feet"))
    np.testing.assert_allclose(a.joint_quat, b.joint_quat)
    assert np.abs(a.root_pos[:, :2] - b.root_pos[:, :2]).max() < 1e-9  # only the height differs
    assert np.abs(a.root_pos[:, 2] - b.root_pos[:, 2]).max() > 1e-4
    with pytest.raises(ValueError, match="deepmimic_ground: expected None, 'clip' or 'feet'"):
        ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "d"), bvh_dir=str(sources[0]), deepmimic_ground="x"))


def test_deepmimic_ground_moves_the_deepmimic_clips_alone(tmp_path, sources):
    bvh_dir, archive = sources
    kw = dict(bvh_dir=str(bvh_dir), deepmimic=str(archive), workers=1, limit=1, mirror=False, progress=False,
              features=False)
    base = ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "base"), **kw))
    dm = ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / "dm"), deepmimic_ground="feet", **kw))
    moved = {}
    for f in sorted((base / "motions").glob("*.npz")):
        a, b = Motion.load(f), Motion.load(dm / "motions" / f.name)
        moved[f.stem] = float(np.abs(a.root_pos - b.root_pos).max())
    assert any(k.startswith("deepmimic") for k in moved) and any(not k.startswith("deepmimic") for k in moved)
    for k, v in moved.items():
        assert (v > 1e-4) if k.startswith("deepmimic") else (v == 0.0), (k, v)


def test_splits_are_deterministic_and_stratified():
    items = []
    for content in ("walk", "run"):
        for style in ("normal", "happy"):
            for take in range(1, 11):
                items.append(ds.ClipSource(f"dataset-2_{content}_{style}_{take:03d}", "bvh", "", "bandai-namco-2",
                                           content, style, f"{take:03d}"))
    for style in ds.STYLE_PHRASES:
        items.append(ds.ClipSource(f"dataset-1_bow_{style}_001", "bvh", "", "bandai-namco-1", "bow", style, "001"))
    for skill in ("walk", "run", "jump", "kick", "punch", "roll", "spin", "crawl"):
        items.append(ds.ClipSource(f"deepmimic_{skill}", "deepmimic", "", "deepmimic", skill, None, skill))
    s1 = ds.split_clips(items, seed=0)
    assert s1 == ds.split_clips(items, seed=0)
    assert s1 != ds.split_clips(items, seed=1)
    for content in ("walk", "run"):
        for style in ("normal", "happy"):
            got = [s1[f"dataset-2_{content}_{style}_{t:03d}"] for t in range(1, 11)]
            assert got.count("train") == 8 and got.count("val") == 1 and got.count("test") == 1
    d1 = [s1[i.id] for i in items if i.source == "bandai-namco-1"]
    assert d1.count("val") == 2 and d1.count("test") == 2
    dm = [s1[i.id] for i in items if i.source == "deepmimic"]
    assert dm.count("val") == 2 and dm.count("test") == 2


def test_captions():
    caps = ds.captions_for("wave-right-hand", "elderly", "k", 4)
    assert len(set(caps)) == 4 and all("right hand" in c for c in caps)
    assert ds.captions_for("walk", "happy", "k") == ds.captions_for("walk", "happy", "k")
    assert ds.swap_left_right("Left hand, then the right; walk-turn-left") == "Right hand, then the left; walk-turn-right"
    assert "jump-twist" in ds.captions_for("jump-twist", None, "x")[0]


def test_cli_prepare_data(sources, tmp_path, capsys):
    bvh_dir, _ = sources
    rc = cli.main(["prepare-data", "--out", str(tmp_path / "c"), "--bvh-dir", str(bvh_dir), "--no-deepmimic",
                   "--no-mirror", "--workers", "1", "--no-progress", "--limit", "2"])
    assert rc == 0
    index = ds.load_index(tmp_path / "c")
    assert len(index["clips"]) == 3  # 2 of dataset-2, 1 of dataset-1
    assert "| **all** | 3 |" in capsys.readouterr().out
    assert cli.main(["prepare-data", "--out", str(tmp_path / "c"), "--bvh-dir", str(bvh_dir)]) == 2


@pytest.mark.slow
def test_worker_processes_give_the_same_corpus(sources, tmp_path):
    bvh_dir, _ = sources
    outs = []
    for w in (1, 2):
        out = ds.prepare_corpus(ds.CorpusConfig(out=str(tmp_path / f"c{w}"), bvh_dir=str(bvh_dir), workers=w,
                                                limit=2, progress=False))
        outs.append(out)
    a, b = (ds.load_index(o) for o in outs)
    assert a == b
    for c in a["clips"]:
        np.testing.assert_array_equal(Motion.load(outs[0] / c["motion"]).joint_quat,
                                      Motion.load(outs[1] / c["motion"]).joint_quat)
