"""Distributed PPO on CPU (gloo, two processes): two ranks with B envs each make the update one
process makes with 2B envs; a distributed resume continues bitwise; checkpoints are per world size.

"The same update" is tested to float32 rounding: the networks see batches of another size and
sums are grouped differently, nothing else differs (same action noise, same mini-batches, same
observation statistics). Point mass, 3 epochs: every parameter within 1e-6 + 1e-5 |x| (measured
<= 6e-8). Warp imitation env, 2 epochs: the simulation amplifies rounding, every parameter
tensor within 1e-3 of its largest magnitude (measured <= 7e-5), the epoch's mean reward, value
loss and joint error within 1e-3 of their values (measured <= 3e-5 on two CPUs).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist

from ppo_dist_worker import SMALL, CounterPointMassEnv, _result, _warp
from warp_physdiff.policy import (Distributed, ObsNormalizer, Trainer, latest_checkpoint, load_actor_critic,
                                  load_checkpoint, local_share, train)

HERE = Path(__file__).resolve().parent


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_local_share_maps_global_samples_to_their_rank():
    T, W, B = 3, 2, 4
    idx = torch.randperm(T * W * B, generator=torch.Generator().manual_seed(0))[:10]
    got = []
    for r in range(W):
        loc = local_share(idx, r, B, W)
        t, e = torch.div(loc, B, rounding_mode="floor"), loc % B + r * B
        got += list(zip((t * W * B + e).tolist(), [r] * len(loc)))
    # every sample lands on exactly one rank, the one holding its env, in the order of idx
    assert sorted(g for g, _ in got) == sorted(idx.tolist())
    assert all(((g % (W * B)) // B) == r for g, r in got)
    assert [g for g, r in got if r == 0] == [i for i in idx.tolist() if (i % (W * B)) // B == 0]


def test_normalizer_merge_is_the_statistics_of_all_data():
    g = torch.Generator().manual_seed(1)
    parts = [torch.randn(n, 3, generator=g, dtype=torch.float64) * 3 + 1 for n in (5, 1, 12)]
    merged = ObsNormalizer(3)
    for p in parts:
        acc = ObsNormalizer(3)
        acc.observe(p)
        merged.merge(acc.count, acc.mean, acc.m2)
    merged.merge(0.0, torch.zeros(3), torch.zeros(3))  # nothing to add
    allx = torch.cat(parts).numpy()
    np.testing.assert_allclose(merged.mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(merged.var.numpy(), allx.var(0), rtol=1e-12)
    assert float(merged.count) == 18
    with pytest.raises(ValueError, match="mean, m2"):
        merged.merge(2.0, torch.zeros(4), torch.zeros(4))


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory):
    """Run the worker on 2 processes (gloo); returns its output folder."""
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with gloo is not available")
    out = tmp_path_factory.mktemp("dist")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(HERE)}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(HERE / "ppo_dist_worker.py"), "--out", str(out), "--num-envs", "8", "--warp"]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


def test_two_ranks_make_the_update_of_one_process(two_ranks):
    one = _result(train(CounterPointMassEnv(16, seed=1), SMALL))
    two = torch.load(two_ranks / "straight.pt", weights_only=True)
    assert two["epoch"] == one["epoch"] == 3
    for k, v in one["params"].items():
        torch.testing.assert_close(two["params"][k], v, rtol=1e-5, atol=1e-6, msg=k)
    assert torch.equal(two["params"]["normalizer.count"], one["params"]["normalizer.count"])
    for m1, m2 in zip(one["metrics"], two["metrics"]):
        for k in ("charts/mean_reward", "charts/episodes_ended", "losses/policy_loss", "losses/value_loss",
                  "losses/approx_kl", "losses/policy_grad_norm", "losses/explained_variance", "env/distance"):
            assert m2[k] == pytest.approx(m1[k], rel=1e-5, abs=1e-7), k


def test_distributed_resume_is_bitwise_and_checkpoints_are_one_per_run(two_ranks):
    straight = torch.load(two_ranks / "straight.pt", weights_only=True)
    resumed = torch.load(two_ranks / "resumed.pt", weights_only=True)
    assert resumed["epoch"] == 3 and len(resumed["metrics"]) == 1
    for k, v in straight["params"].items():
        assert torch.equal(resumed["params"][k], v), k
    assert straight["metrics"][-1] == {**resumed["metrics"][-1], **{k: straight["metrics"][-1][k] for k in
                                       ("charts/env_steps_per_s", "charts/epoch_time_s")}}
    ckdir = two_ranks / "run" / "checkpoints"
    assert sorted(p.name for p in ckdir.iterdir()) == ["epoch_000002", "epoch_000003", "latest.json"]
    state = load_checkpoint(latest_checkpoint(ckdir))
    assert state["world_size"] == 2 and len(state["ranks"]) == 2 and state["env"] is None
    x0, x1 = (r["env"]["x"] for r in state["ranks"])
    assert x0.shape == x1.shape == (8, 2) and not torch.equal(x0, x1)
    # a checkpoint resumes only with its world size; one process refuses it
    with pytest.raises(ValueError, match="2 rank"):
        Trainer(CounterPointMassEnv(16, seed=1), SMALL).load(latest_checkpoint(ckdir))


def test_two_ranks_on_the_warp_imitation_env_match_one_process(two_ranks):
    one = _warp(None, 4, 2)
    two = torch.load(two_ranks / "warp.pt", weights_only=True)
    for k, v in one["params"].items():
        err = (two["params"][k].double() - v.double()).abs().max().item()
        assert err <= 1e-3 * v.abs().max().item() + 1e-9, (k, err)
    m1, m2 = one["metrics"][0], two["metrics"][0]
    # the same amplified rounding as the parameters (1e-3 of the value)
    for k in ("charts/mean_reward", "losses/value_loss", "env/joint_error_m"):
        assert m2[k] == pytest.approx(m1[k], rel=1e-3), k
    # the policy loss is a mean of terms of order 1 (normalised advantages) that nearly cancel
    # (~3e-4): it is compared against the scale of its terms, not its own
    assert m2["losses/policy_loss"] == pytest.approx(m1["losses/policy_loss"], abs=1e-5)


def test_distributed_checks_its_fields():
    with pytest.raises(ValueError, match="rank"):
        Distributed(rank=2, world_size=2)
    with pytest.raises(ValueError, match="world_size"):
        Distributed(rank=0, world_size=0)
    assert Distributed(rank=0, world_size=2).is_main and not Distributed(rank=1, world_size=2).is_main


def test_train_imitation_cli_on_two_ranks_writes_one_checkpoint(tmp_path):
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with gloo is not available")
    import json

    from test_imitation_env import _still, _walk

    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    clips = []
    for i, m in enumerate([_walk(T=40), _still(T=40)]):
        m.save(corpus / "motions" / f"c{i}.npz")
        clips.append({"id": f"c{i}", "split": "train", "num_frames": 40, "motion": f"motions/c{i}.npz"})
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
            "-m", "warp_physdiff.cli", "train-imitation", "--distributed", "--backend", "gloo", "--corpus", str(corpus),
            "--out", str(out), "--device", "cpu", "--num-envs", "4", "--num-steps", "4", "--minibatch-size", "16",
            "--no-progress"]
    p = subprocess.run(base + ["--epochs", "2"], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert p.stdout.count("epochs done: 2") == 1  # rank 0 alone reports
    assert sorted(q.name for q in (out / "checkpoints").iterdir()) == ["epoch_000002", "latest.json"]
    state = load_checkpoint(latest_checkpoint(out / "checkpoints"))
    assert state["epoch"] == 2 and state["world_size"] == 2 and state["extra"]["world_size"] == 2
    assert state["global_step"] == 2 * 4 * 2 * 4  # epochs x steps x ranks x envs
    counts = [r["env"]["episode_count"] for r in state["ranks"]]
    assert all(c.shape == (4,) and bool((c >= 2).all()) for c in counts)  # each rank stepped its own envs
    assert state["extra"]["env"]["config"]["env_id_offset"] == 0
    model, extra = load_actor_critic(latest_checkpoint(out / "checkpoints"))
    assert model.obs_dim == extra["env"]["obs_dim"] and extra["split"] == "train"


def test_init_distributed_needs_torchrun_environment(monkeypatch):
    from warp_physdiff.policy import init_distributed

    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(k, raising=False)
    with pytest.raises(ValueError, match="torchrun"):
        init_distributed("gloo")
    with pytest.raises(ValueError, match="backend"):
        init_distributed("mpi")


def test_exit_process_flushes_and_skips_the_teardown():
    code = ("import atexit, sys\n"
            "from warp_physdiff.policy import exit_process\n"
            "atexit.register(lambda: print('teardown ran'))\n"
            "print('out', end='')\n"
            "sys.stderr.write('err')\n"
            "exit_process(3)\n"
            "print('after')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 3
    assert p.stdout == "out" and p.stderr.endswith("err")  # flushed; neither atexit nor the next line ran
