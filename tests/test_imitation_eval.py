"""Imitation evaluation (CPU): metrics against hand-computed values, imitate / eval-imitation on
small inputs with a tiny random policy, bad input, the learning-curve script."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch

from test_imitation_env import _still, _walk
from warp_physdiff.cli import main
from warp_physdiff.imitation.evaluation import (ImitationEvalConfig, check_reference, imitate, load_motion_file,
                                                result_metrics, tracking_metrics)
from warp_physdiff.motion.motion import Motion, load_motions
from warp_physdiff.policy import ActorCritic
from warp_physdiff.policy.checkpoint import save_checkpoint

from conftest import REPO


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _tiny_policy(seed=0, wrench_bias=0.0) -> ActorCritic:
    torch.manual_seed(seed)
    pol = ActorCritic(790, 75, hidden=(16,))
    with torch.no_grad():
        pol.actor.mean_net[-1].bias[69:] += wrench_bias
    return pol.eval()


def _save_policy(pol: ActorCritic, folder):
    state = {"kind": "warp_physdiff.policy.ppo", "epoch": 3,
             "model_config": {"obs_dim": pol.obs_dim, "act_dim": pol.act_dim, "hidden": list(pol.hidden),
                              "action_std": 0.173, "obs_clip": 5.0},
             "model": pol.state_dict()}
    return save_checkpoint(folder, state, update_latest=False)


# ------------------------------------------------------------------------------- metrics
def _ref(T=6, seed=0):
    return np.random.default_rng(seed).normal(size=(T, 24, 3))


def test_constant_offset_gives_that_global_mpjpe_and_no_other_error():
    ref = _ref()
    sim = ref + np.array([0.03, 0.04, 0.0])  # 5 cm everywhere
    m = tracking_metrics([sim], [ref], np.array([True]))
    assert m.mpjpe_g[0] == pytest.approx(50.0)
    assert m.mpjpe_l[0] == pytest.approx(0.0, abs=1e-9)
    assert m.vel_err[0] == pytest.approx(0.0, abs=1e-9) and m.acc_err[0] == pytest.approx(0.0, abs=1e-9)
    assert m.residual_force[0] == 0.0


def test_one_joint_offset_and_frame_zero_not_counted():
    ref = _ref(T=5)
    sim = ref.copy()
    sim[1:, 7] += [0.0, 0.0, 0.024]  # 24 mm on one of 24 joints, frames 1..4
    sim[0] += 1.0  # frame 0 (the start) does not count in the MPJPEs
    m = tracking_metrics([sim], [ref], np.array([False]))
    assert m.mpjpe_g[0] == pytest.approx(1.0)  # 24 / 24
    assert m.mpjpe_l[0] == pytest.approx(24.0 / 23)  # over the 23 non-pelvis joints
    assert not m.success[0]


def test_drift_gives_velocity_error_and_curvature_acceleration_error():
    T = 7
    ref = _ref(T=T)
    t = np.arange(T)[:, None, None]
    drift = tracking_metrics([ref + t * np.array([0.002, 0.0, 0.0])], [ref], np.array([True]))
    assert drift.vel_err[0] == pytest.approx(2.0)  # 2 mm per frame
    assert drift.acc_err[0] == pytest.approx(0.0, abs=1e-9)
    assert drift.mpjpe_g[0] == pytest.approx(2.0 * np.mean(np.arange(1, T)))
    curve = tracking_metrics([ref + t ** 2 * np.array([0.0, 0.0, 0.0005])], [ref], np.array([True]))
    assert curve.acc_err[0] == pytest.approx(1.0)  # second difference of 0.5 mm t^2 is 1 mm
    # velocity: |(t^2 - (t-1)^2) * 0.5| = 0.5 (2t - 1) mm for t = 1..6: mean 3.0
    assert curve.vel_err[0] == pytest.approx(3.0)


def test_residual_force_and_means_over_clips():
    ref = _ref(T=4)
    w = np.zeros((4, 6))
    w[:, :3] = [3.0, 4.0, 0.0]  # 5 N
    w[:, 3:] = [0.0, 0.0, 2.0]
    w[0] = 1e6  # the start row is not a step
    m = tracking_metrics([ref, ref + [0.01, 0, 0]], [ref, ref], np.array([True, False]), [w, np.zeros((4, 6))])
    assert m.residual_force.tolist() == pytest.approx([5.0, 0.0])
    assert m.residual_torque.tolist() == pytest.approx([2.0, 0.0])
    row = m.mean()
    assert row["success"] == 50.0 and row["mpjpe_g"] == pytest.approx(5.0) and row["mpjpe_g_success"] == 0.0
    assert row["clips"] == 2 and row["frames"] == 8
    with pytest.raises(ValueError, match="sim_joints"):
        tracking_metrics([ref[:2]], [ref[:2]], np.array([True]))


# ------------------------------------------------------------------------------ rollouts
def test_imitate_zero_policy_on_standing_is_a_success_and_errors_match_the_motions():
    res = imitate([_still(T=10), _walk(T=16)], None)
    assert res.success[0] and len(res.failed_frames[0]) == 0
    for ref, sim in zip(res.reference, res.simulated):
        assert sim.num_frames == ref.num_frames and sim.fps == 30.0
    m = result_metrics(res)
    direct = np.linalg.norm(res.simulated[0].joints[1:] - res.reference[0].joints[1:], axis=-1).mean() * 1e3
    assert m.mpjpe_g[0] == pytest.approx(direct) and m.mpjpe_g[0] < 30.0
    assert (m.residual_force == 0).all()


def test_residual_wrench_is_applied_and_can_be_switched_off():
    pol = _tiny_policy(wrench_bias=0.5)
    on = result_metrics(imitate([_still(T=6)], pol))
    off = result_metrics(imitate([_still(T=6)], pol, config=ImitationEvalConfig(residual=False)))
    assert on.residual_force[0] > 10.0 and on.residual_torque[0] > 1.0
    assert off.residual_force[0] == 0.0 and off.residual_torque[0] == 0.0


def test_imitate_command_writes_sim_npz_from_bvh(tmp_path, test_data, capsys):
    pol = _save_policy(_tiny_policy(), tmp_path / "policy")
    out = tmp_path / "sim.npz"
    bvh = test_data / "bandai-namco" / "dataset-2_walk_normal_001_cut.bvh"
    assert main(["imitate", "--motion", str(bvh), "--out", str(out), "--policy", str(pol)]) == 0
    assert "success" in capsys.readouterr().out
    sim = load_motions(out)[0]
    T = sim.num_frames
    assert sim.fps == 30.0 and T == load_motion_file(bvh).num_frames
    with np.load(out) as z:
        assert z["ref_joints"].shape == (T, 24, 3) and z["ref_joint_quat"].shape == (T, 24, 4)
        assert z["success"].dtype == bool and z["success"].shape == ()
        assert z["joint_error"].shape == (T,) and z["root_error"].shape == (T,)
        assert z["residual_wrench"].shape == (T, 6) and z["failed_frames"].dtype == np.int64
        err = np.linalg.norm(z["joints"] - z["ref_joints"], axis=-1).mean(-1)
        np.testing.assert_allclose(z["joint_error"], err, atol=1e-5)
        assert bool(z["success"]) == (len(z["failed_frames"]) == 0)


def _corpus(tmp_path):
    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    clips = []
    for cid, src, split, m in [("w", "bandai-namco-2", "test", _walk(T=20)), ("s", "deepmimic", "test", _still(T=12)),
                               ("t", "bandai-namco-1", "train", _still(T=8))]:
        m.save(corpus / "motions" / f"{cid}.npz")
        clips.append({"id": cid, "source": src, "split": split, "content": "walk", "style": None,
                      "mirrored": False, "mirror_of": None, "num_frames": m.num_frames, "captions": [],
                      "motion": f"motions/{cid}.npz"})
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    return corpus


def test_eval_imitation_command_rows_apart_and_both_settings(tmp_path, capsys):
    corpus = _corpus(tmp_path)
    pol = _save_policy(_tiny_policy(), tmp_path / "policy")
    js = tmp_path / "rows.json"
    assert main(["eval-imitation", "--corpus", str(corpus), "--split", "test", "--policy", str(pol),
                 "--both", "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "test bandai" in text and "test deepmimic" in text and "(epoch 3)" in text
    rows = json.loads(js.read_text())
    assert [r["residual"] for r in rows] == [True, False]
    for r in rows:
        assert r["rows"]["bandai"]["clips"] == 1 and r["rows"]["deepmimic"]["clips"] == 1
        assert r["rows"]["all"]["frames"] == 32
        assert 0.0 <= r["rows"]["all"]["success"] <= 100.0 and np.isfinite(r["rows"]["all"]["mpjpe_g"])
        assert "sim Phys-Err" in r["rows"]["all"] and "ref Phys-Err" in r["rows"]["all"]
    assert rows[1]["rows"]["all"]["residual_force"] == 0.0
    clips = rows[0]["clips"]
    assert [c["id"] for c in clips] == ["w", "s"] and [c["frames"] for c in clips] == [20, 12]
    assert all(c["success"] == (c["failures"] == 0) for c in clips)
    for r, setting in zip(rows, ("on", "off")):
        lost = [c for c in r["clips"] if not c["success"]]
        line = f"residual {setting}: {len(lost)} of 2 clips lost"
        assert (line in text) == bool(lost)
        for c in lost:
            assert f"{c['id']} ({c['failures']})" in text


def test_evaluate_imitation_defaults_to_the_shipped_policy_and_none_is_zero_actions(tmp_path):
    """The Python API scores what ``eval-imitation`` scores by default (the shipped policy); zero
    actions (no residual wrench) only when asked for with None."""
    from warp_physdiff.imitation.evaluation import evaluate_imitation
    from warp_physdiff.imitation.export import load_policy as load_policy_folder, SHIPPED_POLICY

    corpus = _corpus(tmp_path)
    shipped = evaluate_imitation(corpus, "test")
    assert shipped.info["policy"] == SHIPPED_POLICY.name
    assert shipped.info["epoch"] == load_policy_folder(SHIPPED_POLICY)[2].get("epoch")
    assert shipped.tracking.residual_force.max() > 0.0
    zero = evaluate_imitation(corpus, "test", policy=None)
    assert zero.info["policy"] is None and float(np.abs(zero.tracking.residual_force).max()) == 0.0


def test_eval_imitation_command_lists_the_clips_it_loses(tmp_path, capsys):
    """A reference that teleports 1.5 m up mid-clip cannot be followed: the command names it with
    its resets; a clip it follows is not named."""
    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    jump = _still(T=30)
    jump.root_pos[15:, 2] += 1.5
    clips = []
    for cid, m in (("teleport", jump), ("calm", _still(T=30))):
        m.save(corpus / "motions" / f"{cid}.npz")
        clips.append({"id": cid, "source": "bandai-namco-2", "split": "test", "content": "stand", "style": None,
                      "mirrored": False, "mirror_of": None, "num_frames": m.num_frames, "captions": [],
                      "motion": f"motions/{cid}.npz"})
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    assert main(["eval-imitation", "--corpus", str(corpus), "--split", "test", "--policy", "zero"]) == 0
    text = capsys.readouterr().out
    line = [ln for ln in text.splitlines() if "clips lost" in ln]
    assert len(line) == 1 and line[0].startswith("residual on: 1 of 2 clips lost (resets onto the reference): teleport (")
    assert "calm" not in line[0]


# ------------------------------------------------------------------------------ bad input
def test_bad_references_get_clear_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match="at least 3 frames"):
        check_reference(_still(T=2))
    with pytest.raises(ValueError, match="30 fps"):
        check_reference(Motion(20.0, _still(T=5).root_pos, _still(T=5).joint_quat))
    s = _still(T=5)
    with pytest.raises(ValueError, match="offsets.*skeleton"):
        check_reference(Motion(30.0, s.root_pos, s.joint_quat, s.offsets * 1.3))
    with pytest.raises(ValueError, match="motions\\[0\\]"):
        imitate([_still(T=2)], None)
    # a file with NaN, one on another skeleton (joint count), one of another type
    d = s.to_dict()
    d["root_pos"] = d["root_pos"].copy()
    d["root_pos"][2, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **d)
    with pytest.raises(ValueError, match="NaN"):
        load_motion_file(tmp_path / "nan.npz")
    d = s.to_dict()
    d["joint_quat"] = d["joint_quat"][:, :22]
    np.savez(tmp_path / "j22.npz", **d)
    with pytest.raises(ValueError, match="SMPL skeleton"):
        load_motion_file(tmp_path / "j22.npz")
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(ValueError, match=".npz or .bvh"):
        load_motion_file(tmp_path / "a.txt")
    # the command reports the error and exits non-zero
    _still(T=2).save(tmp_path / "short.npz")
    assert main(["imitate", "--motion", str(tmp_path / "short.npz"), "--out", str(tmp_path / "o.npz"),
                 "--policy", "zero"]) != 0
    assert "at least 3 frames" in capsys.readouterr().err
    assert main(["imitate", "--motion", str(tmp_path / "nan.npz"), "--out", str(tmp_path / "o.npz"),
                 "--policy", "zero"]) != 0
    assert "NaN" in capsys.readouterr().err
    _still(T=5).save(tmp_path / "ok.npz")
    assert main(["imitate", "--motion", str(tmp_path / "ok.npz"), "--out", str(tmp_path / "o.npz"),
                 "--policy", str(tmp_path)]) != 0  # not a checkpoint folder
    assert "policy" in capsys.readouterr().err


# -------------------------------------------------------------------------- learning curve
def test_imitation_curve_reads_events_last_value_wins(tmp_path, capsys):
    from torch.utils.tensorboard import SummaryWriter

    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        import imitation_curve
    finally:
        sys.path.pop(0)
    tb = tmp_path / "tb"
    for chunk, (epochs, rew) in enumerate([((1, 2, 3), 0.1), ((3, 4), 0.5)]):  # epoch 3 logged twice
        w = SummaryWriter(str(tb / f"c{chunk}"))
        for e in epochs:
            w.add_scalar("charts/mean_reward", rew * e, e)
            w.add_scalar("env/joint_error_m", 0.1 / e, e)
            w.add_scalar("charts/terminations_per_env_step", 0.01 / e, e)
        w.close()
    curves = imitation_curve.read_curves(tb)
    s, v = curves["mean reward"]
    assert s.tolist() == [1, 2, 3, 4] and v.tolist() == pytest.approx([0.1, 0.2, 1.5, 2.0])
    assert curves["joint error [mm]"][1][0] == pytest.approx(100.0)
    png = tmp_path / "c.png"
    assert imitation_curve.main(["--tb", str(tb), "--out", str(png), "--every", "2"]) == 0
    assert png.stat().st_size > 1000 and "| 4 |" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--tb"):
        imitation_curve.read_curves(tmp_path / "none")


@pytest.mark.cuda
def test_cuda_imitation_matches_cpu():
    from conftest import cuda_available

    if not cuda_available():
        pytest.skip("no CUDA device")
    pol = _tiny_policy(wrench_bias=0.2)
    motions = [_walk(T=20), _still(T=12)]
    cpu = result_metrics(imitate(motions, pol, "cpu"))
    gpu = result_metrics(imitate(motions, pol, "cuda:0"))
    np.testing.assert_allclose(gpu.mpjpe_g, cpu.mpjpe_g, rtol=0.05, atol=1.0)
    np.testing.assert_allclose(gpu.residual_force, cpu.residual_force, rtol=0.05, atol=1.0)
    assert (gpu.success == cpu.success).all()
