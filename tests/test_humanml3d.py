"""HumanML3D features: layout, round trip, definitions against hand checks, stats, corpus build."""

import json

import numpy as np

from warp_physdiff.motion.ops import resample
import pytest
import torch

from _features_synth import J, gait, random_smooth
from warp_physdiff.body import skeleton as sk
from warp_physdiff.motion import humanml3d as h
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion


def _feats(m, **kw):
    m20 = resample(m, 20.0)
    f, c = h.joints_to_features(m20.joints, m20.joint_quat, h.FeatureConfig(**kw))
    return m20, f, c


def test_layout():
    assert h.FEATURE_DIM == 263
    sizes = [s.stop - s.start for s in h.FEATURE_SLICES.values()]
    assert sizes == [1, 2, 1, 63, 126, 66, 4]
    assert sum(sizes) == 263


@pytest.mark.parametrize("make", [gait, random_smooth])
def test_round_trip_under_1mm(make):
    m20, f, c = _feats(make())
    assert f.shape == (m20.num_frames - 1, 263)
    rec = h.recover_from_ric(torch.as_tensor(f, dtype=torch.float32)).double().numpy()
    back = c.to_world(rec)
    err = np.linalg.norm(back - m20.joints[:-1, :22], axis=-1).max()
    assert err < 1e-3, err
    # float64 is exact to rounding
    back64 = c.to_world(h.recover_from_ric(f))
    assert np.abs(back64 - m20.joints[:-1, :22]).max() < 1e-9


def test_batched_torch_recover_matches_single_and_has_grad():
    fs = [_feats(gait(T=45, turn_rate=r))[1] for r in (0.0, 0.5, -0.8)]
    batch = torch.tensor(np.stack(fs), dtype=torch.float64, requires_grad=True)
    out = h.recover_from_ric(batch)
    assert out.shape == (3, fs[0].shape[0], 22, 3)
    for i, f in enumerate(fs):
        np.testing.assert_allclose(out[i].detach().numpy(), h.recover_from_ric(f), atol=1e-12)
    out.sum().backward()
    assert torch.isfinite(batch.grad).all() and batch.grad.abs().sum() > 0


def test_canonical_frame_definitions():
    m20, f, c = _feats(gait(yaw0=1.0))
    rec = h.recover_from_ric(f)  # canonical Y up
    assert abs(rec[..., 1].min()) < 1e-9  # lowest joint on the floor (last frame dropped: >= 0)
    np.testing.assert_allclose(rec[0, 0, [0, 2]], 0.0, atol=1e-12)  # root starts at the origin
    # first frame faces +z: the hips+shoulders across vector points to -x (our right = -Y = -x)
    across = rec[0, J["R_Hip"]] - rec[0, J["L_Hip"]] + rec[0, J["R_Shoulder"]] - rec[0, J["L_Shoulder"]]
    assert across[0] < 0 and abs(across[2]) < 1e-9
    # floor recorded: the lowest world joint height of the clip
    assert abs(c.floor - m20.joints[:, :22, 2].min()) < 1e-12


def test_root_channels_by_hand():
    # a straight walk along +X at 1.2 m/s with no turn: heading stays +z, vz = 1.2 / 20 m per frame
    m20, f, _ = _feats(gait(speed=1.2, turn_rate=0.0, yaw0=0.0, sway=0.0))
    np.testing.assert_allclose(f[:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(f[:, 2], 1.2 / 20.0, atol=2e-3)
    np.testing.assert_allclose(f[:, 1], 0.0, atol=2e-3)
    np.testing.assert_allclose(f[:, 3], m20.joints[:-1, 0, 2] - m20.joints[:, :22, 2].min(), atol=1e-12)


def test_turning_rate_is_half_heading_change():
    # heading change per 20 fps frame = turn_rate / 20 (a left turn); HumanML3D stores half the
    # change of the world-to-heading rotation (arcsin of its q_y): minus half the heading change
    m20, f, _ = _feats(gait(turn_rate=0.6, T=90, sway=0.0), facing_sigma=0.0)
    np.testing.assert_allclose(f[1:-1, 0], -0.5 * 0.6 / 20.0, atol=1e-6)


def test_turn_through_180_degrees():
    # a full circle: the heading crosses +-180 deg relative to the first frame; the round trip must hold
    m20, f, c = _feats(gait(turn_rate=2.5, T=120, sway=0.0))
    assert np.all(f[1:, 0] < 0)  # a steady left turn: negative in every frame
    back = c.to_world(h.recover_from_ric(f))
    assert np.abs(back - m20.joints[:-1, :22]).max() < 1e-9


def test_rot6d_holds_true_local_rotations():
    m20, f, _ = _feats(random_smooth(seed=3))
    d6 = f[:, h.FEATURE_SLICES["rot6d"]].reshape(-1, 21, 6)
    R_yup = rot.sixd_to_matrix(d6)
    P = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
    R = P.T @ R_yup @ P
    np.testing.assert_allclose(R, rot.quat_to_matrix(m20.joint_quat[:-1, 1:22]), atol=1e-12)


def test_foot_contacts_threshold():
    m = gait()
    m20, f, _ = _feats(m)
    pos = sk.zup_to_yup(m20.joints)
    fid = [J["L_Ankle"], J["L_Foot"], J["R_Ankle"], J["R_Foot"]]
    d2 = ((pos[1:, fid] - pos[:-1, fid]) ** 2).sum(-1)
    np.testing.assert_array_equal(f[:, -4:], (d2 < 0.002).astype(float))
    assert 0 < f[:, -4:].mean() < 1


def test_features_to_joints_zup_and_sole_offset():
    m20, f, c = _feats(gait(yaw0=0.0, turn_rate=0.0))
    j = h.features_to_joints(torch.as_tensor(f), sole_offset=c.floor).numpy()
    np.testing.assert_allclose(j[..., 2], m20.joints[:-1, :22, 2], atol=1e-9)  # heights back in the world


def test_features_to_motion_reproduces_joints():
    m20, f, c = _feats(random_smooth(seed=5))
    back = h.features_to_motion(torch.as_tensor(f), sole_offset=c.floor)
    assert back.num_frames == m20.num_frames - 1
    canon = h.features_to_joints(f, sole_offset=c.floor)
    assert np.linalg.norm(back.joints[:, :22] - canon, axis=-1).max() < 1e-9
    np.testing.assert_allclose(rot.quat_canonical(back.joint_quat[:, 1:22]),
                               rot.quat_canonical(m20.joint_quat[:-1, 1:22]), atol=1e-9)


def test_stats_group_std_and_normalize():
    fs = [_feats(gait(turn_rate=r))[1] for r in (0.1, 0.7)]
    st = h.compute_stats(fs)
    data = np.concatenate(fs)
    np.testing.assert_allclose(st.mean, data.mean(0))
    sl = h.FEATURE_SLICES["ric"]
    np.testing.assert_allclose(st.std[sl], data.std(0)[sl].mean())
    x = torch.as_tensor(fs[0])
    np.testing.assert_allclose(st.denormalize(st.normalize(x)).numpy(), fs[0], atol=1e-12)


def test_bad_input_raises():
    m20 = resample(gait(), 20.0)
    joints = m20.joints.copy()
    joints[5, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"joints.*frame 5"):
        h.joints_to_features(joints, m20.joint_quat)
    with pytest.raises(ValueError, match="joints: expected shape"):
        h.joints_to_features(m20.joints[:, :10], m20.joint_quat)
    with pytest.raises(ValueError, match="local_quat"):
        h.joints_to_features(m20.joints, m20.joint_quat[:-1])
    f, _ = h.joints_to_features(m20.joints, m20.joint_quat)
    bad = torch.as_tensor(f).clone()
    bad[7, 100] = float("inf")
    with pytest.raises(ValueError, match="data.*frame 7"):
        h.recover_from_ric(bad)
    with pytest.raises(ValueError, match="263"):
        h.recover_from_ric(torch.zeros(4, 262))
    with pytest.raises(ValueError, match="FeatureConfig.contact_threshold"):
        h.joints_to_features(m20.joints, m20.joint_quat, h.FeatureConfig(contact_threshold=-1.0))


def test_resample_slerp():
    m = gait(T=31, fps=30.0)
    r = resample(m, 20.0)
    assert r.num_frames == 21 and r.fps == 20.0
    np.testing.assert_allclose(r.root_pos[2], m.root_pos[3])  # t = 0.1 s
    np.testing.assert_allclose(r.root_pos[1], 0.5 * (m.root_pos[1] + m.root_pos[2]))
    q = rot.quat_slerp(m.joint_quat[1], m.joint_quat[2], 0.5)
    np.testing.assert_allclose(rot.quat_canonical(r.joint_quat[1]), rot.quat_canonical(q), atol=1e-12)


def _corpus(tmp_path, n=3):
    clips = []
    (tmp_path / "motions").mkdir()
    for i in range(n):
        cid = f"clip{i}"
        m = gait(T=40 + 5 * i, turn_rate=0.2 * i)
        m.save(tmp_path / "motions" / f"{cid}.npz")
        clips.append({"id": cid, "source": "deepmimic", "split": "train" if i < n - 1 else "test",
                      "content": "walk", "style": None, "mirrored": False, "mirror_of": None,
                      "num_frames": m.num_frames, "captions": ["a person walks"], "motion": f"motions/{cid}.npz"})
    (tmp_path / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "contents": ["walk"], "styles": [], "clips": clips}))
    return clips


def test_build_corpus_features(tmp_path):
    clips = _corpus(tmp_path)
    (tmp_path / "features").mkdir()
    np.save(tmp_path / "features" / "gone.npy", np.zeros((2, 263), np.float32))  # a clip since removed
    meta = h.build_corpus_features(tmp_path, progress=False)
    out = tmp_path / "features"
    for c in clips:
        f = np.load(out / f"{c['id']}.npy")
        T20 = int(np.floor((c["num_frames"] - 1) / 30 * 20 + 1e-9)) + 1
        assert f.dtype == np.float32 and f.shape == (T20 - 1, 263)
    mean, std = np.load(out / "mean.npy"), np.load(out / "std.npy")
    assert mean.shape == std.shape == (263,)
    train = np.concatenate([np.load(out / f"{c['id']}.npy") for c in clips if c["split"] == "train"]).astype(np.float64)
    np.testing.assert_allclose(mean, train.mean(0), rtol=1e-5, atol=1e-6)
    disk = json.loads((out / "meta.json").read_text())
    assert disk["fps"] == 20 and disk["dim"] == 263 and disk == meta
    assert 0.0 < disk["sole_offset"] < 0.1  # lowest joint (a toe or ankle) a few cm above the sole
    assert not (out / "gone.npy").exists()


def test_prepare_features_cli(tmp_path):
    from warp_physdiff.cli import main

    _corpus(tmp_path, n=2)
    assert main(["prepare-features", "--corpus", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "features" / "meta.json").is_file()
    assert main(["prepare-features", "--corpus", str(tmp_path / "missing")]) == 2


@pytest.mark.parametrize("make", [gait, random_smooth])
def test_canonical_windows_match_features_of_the_windows_joints(make):
    """A window cut from a clip's rows, re-canonicalised in torch, equals the numpy features of
    that stretch of the clip's joints (own floor, own first facing, own heading edges)."""
    m20 = resample(make(T=150) if make is gait else make(T=150, seed=3), 20.0)
    f, _ = h.joints_to_features(m20.joints, m20.joint_quat)
    T = f.shape[0]
    cuts = [(0, T), (0, 30), (7, 25), (T - 40, 40), (20, 9), (3, 2)]
    L = max(n for _, n in cuts)
    x = np.zeros((len(cuts), L, 263))
    for k, (s, n) in enumerate(cuts):
        x[k, :n] = f[s:s + n]
        x[k, n:] = 5.0  # anything finite past the length
    out = h.canonical_windows(torch.as_tensor(x), torch.tensor([n for _, n in cuts])).numpy()
    for k, (s, n) in enumerate(cuts):
        ref, _ = h.joints_to_features(m20.joints[s:s + n + 1], m20.joint_quat[s:s + n + 1])
        assert ref.shape == (n, 263)
        np.testing.assert_allclose(out[k, :n], ref, atol=1e-9, err_msg=f"window {s}+{n}")
        assert not out[k, n:].any()
    # a window from the clip's first row is the clip's own rows; a later one differs in its first yaw-rate row
    np.testing.assert_allclose(out[0, :T], f, atol=1e-9)
    assert abs(out[2, 0, 0] - f[7, 0]) > 1e-4


def test_canonical_windows_bad_input():
    x = torch.zeros(2, 5, 263)
    with pytest.raises(ValueError, match="lengths"):
        h.canonical_windows(x, torch.tensor([0, 5]))
    with pytest.raises(ValueError, match="lengths"):
        h.canonical_windows(x, torch.tensor([3, 6]))
    with pytest.raises(ValueError, match="data"):
        h.canonical_windows(torch.zeros(5, 263), torch.tensor([3]))
