"""PhysicsProjector (CPU): lengths and fps kept, failures reset onto the reference, checkpoints, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from test_imitation_env import _still, _walk
from warp_physdiff.cli import main
from warp_physdiff.imitation.evaluation import imitate
from warp_physdiff.imitation.projector import PhysicsProjector
from warp_physdiff.motion.ops import resample as resample_motion
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.policy import ActorCritic


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_resample_motion():
    m = _walk(T=21)
    same = resample_motion(m, 30.0)
    np.testing.assert_allclose(same.root_pos, m.root_pos, atol=1e-12)
    np.testing.assert_allclose(np.abs((same.joint_quat * m.joint_quat).sum(-1)), 1.0, atol=1e-9)
    half = resample_motion(m, 15.0)
    assert half.num_frames == 11 and half.fps == 15.0
    np.testing.assert_allclose(half.root_pos, m.root_pos[::2], atol=1e-12)
    assert resample_motion(m, 60.0, 5).num_frames == 5
    with pytest.raises(ValueError, match="fps"):
        resample_motion(m, 0.0)


def test_zero_action_projection_keeps_length_fps_and_flags():
    walk20 = resample_motion(_walk(T=30), 20.0)
    single = _still(T=1)
    ins = [_still(T=9), walk20, single]
    res = PhysicsProjector(None).project_with_info(ins)
    for a, b in zip(ins, res.motions):
        assert (b.num_frames, b.fps) == (a.num_frames, a.fps)
        assert np.isfinite(b.root_pos).all() and np.isfinite(b.joint_quat).all()
        np.testing.assert_allclose(b.root_pos[0, :2], a.root_pos[0, :2], atol=1e-5)
        assert b.root_pos[0, 2] >= a.root_pos[0, 2] - 1e-5  # lifted, never lowered
    assert res.success[0] and res.motions[0].meta["physics_success"] is True
    assert res.failed_frames[0] == [] and res.joint_error[0] < 0.05
    assert res.success.shape == (3,) and len(res.failed_frames) == 3


def test_failures_reset_onto_the_reference_at_that_frame():
    T = 12
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    root = np.tile([0.0, 0.0, 0.95], (T, 1))
    root[6:, 0] += 2.0  # the reference teleports 2 m at frame 6
    jump = Motion(30.0, root, q, name="jump")
    res = PhysicsProjector(None).project_with_info([jump, _still(T=12)])
    assert not res.success[0] and res.success[1]
    assert res.failed_frames[0][0] == 6 and res.motions[0].meta["physics_failed_frames"] == res.failed_frames[0]
    out = res.motions[0]
    np.testing.assert_allclose(out.root_pos[6, :2], root[6, :2], atol=1e-5)  # back on the reference
    assert out.num_frames == T


def test_policy_and_bad_input():
    torch.manual_seed(0)
    policy = ActorCritic(790, 75, hidden=(16,))
    out = PhysicsProjector(policy).project([_still(T=5)])
    assert out[0].num_frames == 5 and np.isfinite(out[0].root_pos).all()
    with pytest.raises(ValueError, match="act_dim"):
        PhysicsProjector(ActorCritic(790, 70, hidden=(8,)))
    with pytest.raises(ValueError, match="motions"):
        PhysicsProjector(None).project([])


def test_train_imitation_cli_and_projection_from_its_checkpoint(tmp_path, capsys):
    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    clips = []
    for i, m in enumerate([_walk(T=40), _still(T=40)]):
        m.save(corpus / "motions" / f"c{i}.npz")
        clips.append({"id": f"c{i}", "split": "train", "num_frames": 40, "motion": f"motions/c{i}.npz"})
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    out = tmp_path / "run"
    argv = ["train-imitation", "--corpus", str(corpus), "--out", str(out), "--device", "cpu", "--num-envs", "8",
            "--num-steps", "4", "--minibatch-size", "32", "--no-progress"]
    assert main(argv + ["--epochs", "1"]) == 0
    assert "epochs done: 1" in capsys.readouterr().out
    assert main(argv + ["--epochs", "2", "--resume"]) == 0
    assert "epochs done: 2" in capsys.readouterr().out
    ck = out / "checkpoints" / "epoch_000002"
    assert ck.is_dir() and max(p.stat().st_size for p in ck.iterdir()) < 16 * 2**20
    proj = PhysicsProjector(ck)
    assert proj.env_config.episode_frames == 32
    assert proj.project([_still(T=4)])[0].num_frames == 4
    assert main(["train-imitation", "--corpus", str(tmp_path / "nothing"), "--out", str(out), "--device", "cpu"]) == 2
    pack = tmp_path / "train.npz"
    assert main(["pack-motions", "--corpus", str(corpus), "--out", str(pack)]) == 0
    assert "2 clips, 80 frames" in capsys.readouterr().out
    out2 = tmp_path / "run2"
    assert main(["train-imitation", "--corpus", str(pack), "--out", str(out2), "--device", "cpu", "--num-envs", "8",
                 "--num-steps", "4", "--minibatch-size", "32", "--epochs", "1", "--compact-checkpoints",
                 "--keep-checkpoints", "1", "--no-progress"]) == 0
    assert len(list((out2 / "checkpoints").glob("epoch_*"))) == 1
    # failure-weighted starts: the flags reach the env config saved with the run (and its projector)
    out3 = tmp_path / "run3"
    assert main(["train-imitation", "--corpus", str(pack), "--out", str(out3), "--device", "cpu", "--num-envs", "8",
                 "--num-steps", "4", "--minibatch-size", "32", "--epochs", "1", "--hard-start-share", "0.4",
                 "--hard-start-half-life", "640", "--hard-start-exclude", "still", "--no-progress"]) == 0
    cfg = PhysicsProjector(out3 / "checkpoints" / "epoch_000001").env_config
    assert (cfg.hard_start_share, cfg.hard_start_half_life, cfg.hard_start_exclude) == (0.4, 640.0, ("still",))
    # its training-only start settings do not follow it into tracking: clips named otherwise project
    proj3 = PhysicsProjector(out3 / "checkpoints" / "epoch_000001")
    assert proj3.project([_walk(T=6)])[0].num_frames == 6
    assert len(imitate([_walk(T=6)], out3 / "checkpoints" / "epoch_000001").simulated) == 1
    capsys.readouterr()
    assert main(["train-imitation", "--corpus", str(pack), "--out", str(tmp_path / "run5"), "--device", "cpu",
                 "--num-envs", "8", "--num-steps", "4", "--minibatch-size", "32", "--epochs", "1",
                 "--hard-start-share", "0.4", "--hard-start-exclude", "deepmimic_*", "--no-progress"]) == 2
    assert "ImitationEnvConfig.hard_start_exclude: 'deepmimic_*' matches no clip of the library" in capsys.readouterr().err
    capsys.readouterr()
    assert main(["train-imitation", "--corpus", str(pack), "--out", str(tmp_path / "run4"), "--device", "cpu",
                 "--hard-start-share", "2"]) == 2
    assert "ImitationEnvConfig.hard_start_share: expected a number in [0, 1], got 2.0" in capsys.readouterr().err
    assert not (tmp_path / "run4").exists()
