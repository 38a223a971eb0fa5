"""PPO checkpoints: sharded files under the size bound, bitwise reload, exact resume."""

from __future__ import annotations

import dataclasses
import os
import signal

import pytest
import torch

from ppo_point_mass import PointMassEnv
from warp_physdiff.policy import (ActorCritic, Args, Trainer, latest_checkpoint, load_actor_critic,
                                  load_checkpoint, save_checkpoint, train)


pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = Args(seed=3, epochs=4, num_steps=8, update_epochs=2, minibatch_size=64, hidden=(32, 32),
             policy_lr=1e-3, value_lr=1e-3, checkpoint_every=2, progress_bar=False)


def test_sharded_roundtrip_is_bitwise_and_files_stay_under_bound(tmp_path):
    g = torch.Generator().manual_seed(0)
    state = {
        "big": torch.randn(1000, 10, generator=g),  # 40 kB: split over several files
        "half": torch.randn(300, generator=g).half(),
        "ints": torch.arange(5),
        "nested": {3: {"step": torch.tensor(7.0)}, "lr": 1e-4, "betas": (0.9, 0.999), "name": "x", "none": None},
        "list": [1, 2.5, torch.ones(2, 2)],
    }
    path = save_checkpoint(tmp_path / "ck" / "epoch_000001", state, max_file_bytes=16 * 1024)
    sizes = [p.stat().st_size for p in path.glob("shard_*.pt")]
    assert len(sizes) >= 3 and max(sizes) < 16 * 1024 + 4096  # tensor data <= bound, plus pickle framing
    back = load_checkpoint(path)
    assert torch.equal(back["big"], state["big"]) and back["half"].dtype == torch.float16
    assert torch.equal(back["half"], state["half"]) and torch.equal(back["ints"], state["ints"])
    assert back["nested"][3]["step"].item() == 7.0 and back["nested"]["betas"] == (0.9, 0.999)
    assert back["nested"]["lr"] == 1e-4 and back["nested"]["none"] is None and back["list"][1] == 2.5
    assert latest_checkpoint(tmp_path / "ck") == path
    with pytest.raises(ValueError, match="state.bad"):
        save_checkpoint(tmp_path / "ck2" / "e", {"bad": object()})


def test_full_size_policy_checkpoint_files_are_under_16_mib(tmp_path):
    # the paper's networks for a 900-d observation and 75-d action, with Adam moments in fp32
    model = ActorCritic(900, 75)
    n_params = sum(p.numel() for p in model.parameters())
    assert n_params > 5_000_000
    opt = torch.optim.Adam(model.parameters())
    model.critic(torch.zeros(2, 900)).sum().backward()
    model.actor(torch.zeros(2, 900)).sum().backward()
    opt.step()
    path = save_checkpoint(tmp_path / "epoch_000000", {"model": dict(model.state_dict()), "opt": opt.state_dict()})
    sizes = [p.stat().st_size for p in path.iterdir()]
    assert sum(sizes) > 3 * 4 * n_params  # weights and both moments, uncompressed fp32
    assert max(sizes) < 16 * 2**20


def _params(model):
    return [p.detach().clone() for p in model.state_dict().values()]


@pytest.mark.parametrize("reset_every_epoch", [True, False])
def test_resume_continues_bitwise(tmp_path, reset_every_epoch):
    args = dataclasses.replace(SMALL, reset_every_epoch=reset_every_epoch)
    straight = train(PointMassEnv(num_envs=16, horizon=5, seed=1), args)
    run = tmp_path / "run"
    first = train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(args, epochs=2), run_dir=run)
    assert first.epoch == 2 and first.checkpoint is not None
    resumed = train(PointMassEnv(num_envs=16, horizon=5, seed=99), args, run_dir=run, resume=True)
    assert resumed.epoch == 4 and len(resumed.metrics) == 2
    for a, b in zip(_params(straight.model), _params(resumed.model)):
        assert torch.equal(a, b)
    for k in ("charts/mean_reward", "losses/policy_loss", "losses/value_loss"):
        assert straight.metrics[3][k] == resumed.metrics[1][k]
    model, extra = load_actor_critic(latest_checkpoint(run / "checkpoints"))
    obs = torch.randn(3, 4)
    torch.testing.assert_close(model.act(obs), resumed.model.act(obs), rtol=0, atol=0)
    assert (run / "tb").is_dir()


def test_sigterm_stops_with_a_checkpoint_and_the_resume_matches_a_straight_run(tmp_path):
    straight = train(PointMassEnv(num_envs=16, horizon=5, seed=1), SMALL)
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    run = tmp_path / "run"

    def terminate_after(epoch, metrics):
        if epoch == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    first = train(PointMassEnv(num_envs=16, horizon=5, seed=1), SMALL, run_dir=run, progress_fn=terminate_after)
    assert first.epoch == 1 and first.stopped_early and first.checkpoint.name == "epoch_000001"
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    resumed = train(PointMassEnv(num_envs=16, horizon=5, seed=99), SMALL, run_dir=run, resume=True)
    assert resumed.epoch == 4 and not resumed.stopped_early
    for a, b in zip(_params(straight.model), _params(resumed.model)):
        assert torch.equal(a, b)

    def interrupt_twice(epoch, metrics):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        train(PointMassEnv(num_envs=16, horizon=5, seed=1), SMALL, run_dir=tmp_path / "run2", progress_fn=interrupt_twice)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert latest_checkpoint(tmp_path / "run2" / "checkpoints") is None  # interrupted, not stopped: nothing saved


def test_compact_checkpoints_store_bfloat16_moments_and_resume_close(tmp_path):
    args = dataclasses.replace(SMALL, hidden=(256, 256))
    straight = train(PointMassEnv(num_envs=16, horizon=5, seed=1), args)
    full = Trainer(PointMassEnv(num_envs=16, horizon=5, seed=1), args, run_dir=tmp_path / "full")
    full.train_epoch()
    full_size = sum(p.stat().st_size for p in full.save().iterdir())
    run = tmp_path / "run"
    train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(args, epochs=2, compact_checkpoints=True),
          run_dir=run)
    ck = latest_checkpoint(run / "checkpoints")
    state = load_checkpoint(ck)
    moments = [st["exp_avg_sq"] for st in state["optimizer"]["state"].values()]
    assert all(m.dtype == torch.bfloat16 for m in moments)
    assert sum(p.stat().st_size for p in ck.iterdir()) < 0.75 * full_size
    resumed = train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(args, compact_checkpoints=True),
                    run_dir=run, resume=True)
    diffs = [(a - b).abs().max().item() for a, b in zip(_params(straight.model), _params(resumed.model))]
    assert max(diffs) < 1e-3


def test_load_rejects_other_network_shapes(tmp_path):
    t = Trainer(PointMassEnv(num_envs=16), SMALL, run_dir=tmp_path)
    path = t.save()
    other = Trainer(PointMassEnv(num_envs=16), dataclasses.replace(SMALL, hidden=(16,)), run_dir=tmp_path)
    with pytest.raises(ValueError, match="hidden"):
        other.load(path)


def test_load_rejects_a_generator_of_another_device_before_changing_anything(tmp_path):
    t = Trainer(PointMassEnv(num_envs=16), SMALL, run_dir=tmp_path)
    state = t.state_dict()
    # a CUDA generator's state is 16 bytes (seed and offset), a CPU one's 5056
    state["rng"] = {**state["rng"], "generator": torch.zeros(16, dtype=torch.uint8), "cuda": torch.zeros(16, dtype=torch.uint8)}
    other = Trainer(PointMassEnv(num_envs=16), dataclasses.replace(SMALL, seed=SMALL.seed + 1), run_dir=tmp_path)
    before = _params(other.model)
    with pytest.raises(ValueError, match="saved on a cuda device.*this trainer's cpu device"):
        other.load_state_dict(state)
    assert all(torch.equal(a, b) for a, b in zip(before, _params(other.model))) and other.epoch == 0


def test_init_from_starts_a_new_run_from_the_networks_and_resume_then_wins(tmp_path):
    base = train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(SMALL, epochs=2),
                 run_dir=tmp_path / "base")
    ck = latest_checkpoint(tmp_path / "base" / "checkpoints")
    # exactly the checkpoint's networks (observation normaliser included), counters at 0
    zero = Trainer(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(SMALL, seed=7))
    zero.load_networks(ck)
    assert zero.epoch == 0 and zero.global_step == 0
    for a, b in zip(_params(base.model), _params(zero.model)):
        assert torch.equal(a, b)
    # a fine-tune: its own epochs from 0 in its own folder, the base run untouched
    run = tmp_path / "fine"
    fine = train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(SMALL, epochs=1, seed=7),
                 run_dir=run, init_from=ck)
    assert fine.epoch == 1 and latest_checkpoint(run / "checkpoints").name == "epoch_000001"
    assert any(not torch.equal(a, b) for a, b in zip(_params(base.model), _params(fine.model)))
    # the same command with --resume continues the fine-tune, not the base checkpoint
    more = train(PointMassEnv(num_envs=16, horizon=5, seed=1), dataclasses.replace(SMALL, epochs=2, seed=7),
                 run_dir=run, resume=True, init_from=ck)
    assert more.epoch == 2 and len(more.metrics) == 1
    assert latest_checkpoint(tmp_path / "base" / "checkpoints") == ck


def test_init_from_rejects_a_missing_folder_and_other_networks(tmp_path):
    with pytest.raises(ValueError, match="init_from: expected a PPO checkpoint folder"):
        train(PointMassEnv(num_envs=16), SMALL, init_from=tmp_path / "nothing")
    path = Trainer(PointMassEnv(num_envs=16), SMALL, run_dir=tmp_path).save()
    other = Trainer(PointMassEnv(num_envs=16), dataclasses.replace(SMALL, hidden=(16,)))
    before = _params(other.model)
    with pytest.raises(ValueError, match="init_from: .*hidden=\\(32, 32\\)"):
        other.load_networks(path)
    assert all(torch.equal(a, b) for a, b in zip(before, _params(other.model)))


def test_args_validation():
    with pytest.raises(ValueError, match="minibatch_size"):
        Args(num_steps=8, minibatch_size=100).sizes(16)
    s = Args(num_steps=32, minibatch_size=16384).sizes(8192)
    assert (s.batch_size, s.num_minibatches) == (262144, 16)
