"""ImitationEnv.step makes no host syncs (CPU), and its CUDA-graph replay matches the eager step (CUDA)."""

from __future__ import annotations

import sys
from contextlib import contextmanager

import numpy as np
import pytest
import torch

from conftest import REPO, cuda_available
from test_imitation_env import _still, _walk
from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig
from warp_physdiff.imitation.library import MotionLibrary

pytestmark = pytest.mark.usefixtures("one_torch_thread")

sys.path.insert(0, str(REPO / "benchmarks"))

_SYNC_METHODS = ("item", "cpu", "numpy", "tolist", "__bool__", "__int__", "__float__", "__index__", "nonzero")


class HostSync(AssertionError):
    """A tensor was read on the host (or given a data-dependent shape) inside the step."""


@contextmanager
def no_host_sync(monkeypatch):
    """Make every tensor-to-host read raise :class:`HostSync`: ``item``, ``cpu``, ``numpy``,
    ``tolist``, ``bool()``/``int()``/``float()``/index use, ``nonzero`` (also ``torch.nonzero``,
    ``torch.masked_select``) and boolean-mask indexing (a data-dependent shape, a sync on CUDA)."""

    def raiser(name):
        def f(*args, **kwargs):
            raise HostSync(f"host sync in the step: {name}")
        return f

    get, set_ = torch.Tensor.__getitem__, torch.Tensor.__setitem__

    def bool_mask(idx) -> bool:
        items = idx if isinstance(idx, tuple) else (idx,)
        return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items)

    def getitem(self, idx):
        if bool_mask(idx):
            raise HostSync("host sync in the step: boolean-mask indexing")
        return get(self, idx)

    def setitem(self, idx, value):
        if bool_mask(idx):
            raise HostSync("host sync in the step: boolean-mask assignment")
        return set_(self, idx, value)

    as_tensor = torch.as_tensor

    def from_host(data, *args, **kwargs):
        # a tensor made from host data (a Python list, a number, a numpy array) is a host-to-device
        # copy on CUDA, which a graph capture refuses; existing tensors pass through
        if not isinstance(data, torch.Tensor):
            raise HostSync("host-to-device copy in the step: torch.as_tensor of host data")
        return as_tensor(data, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(torch, "tensor", raiser("host-to-device copy: torch.tensor"))
        m.setattr(torch, "as_tensor", from_host)
        for name in _SYNC_METHODS:
            m.setattr(torch.Tensor, name, raiser(f"Tensor.{name}"))
        m.setattr(torch, "nonzero", raiser("torch.nonzero"))
        m.setattr(torch, "masked_select", raiser("torch.masked_select"))
        m.setattr(torch.Tensor, "__getitem__", getitem)
        m.setattr(torch.Tensor, "__setitem__", setitem)
        yield


def _library(device="cpu"):
    return MotionLibrary([_walk(), _still()], device=device)


def test_the_guard_catches_host_syncs(monkeypatch):
    x = torch.arange(4.0)
    with no_host_sync(monkeypatch):
        for read in (lambda: x.sum().item(), lambda: bool(x[0] > 1), lambda: float(x[1]), lambda: x.tolist(),
                     lambda: x.cpu(), lambda: x.numpy(), lambda: x[x > 1], lambda: torch.nonzero(x),
                     lambda: [0, 1][x.to(torch.int64)[1]], lambda: torch.tensor([1.0, 0.0]),
                     lambda: torch.as_tensor(np.arange(3)), lambda: torch.as_tensor([1, 2])):
            with pytest.raises(HostSync):
                read()
        torch.where(x > 1, x, -x)  # device-side selection is fine
        torch.as_tensor(x, dtype=torch.float64)  # a tensor already on its device is fine
    assert x.sum().item() == 6.0  # restored afterwards


def test_step_makes_no_host_sync(monkeypatch):
    # short episodes and a tight termination bound: within a few steps envs truncate, terminate
    # and are reset inside the step, so the masked-reset path runs under the guard too
    cfg = ImitationEnvConfig(seed=5, episode_frames=2, termination_distance=0.05)
    env = ImitationEnv(_library(), num_envs=4, config=cfg)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    env.step(torch.zeros(4, 75))  # warm-up (Warp module loading)
    ended = torch.zeros(4, dtype=torch.bool)
    for _ in range(4):
        action = 0.5 * torch.randn(4, 75, generator=gen)
        with no_host_sync(monkeypatch):
            obs, reward, terminated, truncated, info = env.step(action)
        ended |= terminated | truncated
    assert ended.all() and torch.isfinite(obs).all() and torch.isfinite(reward).all()


def test_cuda_graph_step_is_ignored_on_cpu():
    lib = _library()
    plain = ImitationEnv(lib, num_envs=3, config=ImitationEnvConfig(seed=2, episode_frames=2))
    graphed = ImitationEnv(lib, num_envs=3, config=ImitationEnvConfig(seed=2, episode_frames=2, cuda_graph_step=True))
    assert graphed._graphed is None
    torch.testing.assert_close(plain.reset(), graphed.reset(), rtol=0, atol=0)
    for k in range(3):
        a = torch.full((3, 75), 0.1 * k)
        pa, ga = plain.step(a), graphed.step(a)
        for x, y in zip(pa[:4], ga[:4]):
            assert torch.equal(x, y)
        assert torch.equal(pa[4]["final_obs"], ga[4]["final_obs"])
    with pytest.raises(ValueError, match="cuda_graph_step: expected a bool"):
        ImitationEnvConfig(cuda_graph_step=1)


def test_teacher_forced_comparison_and_its_rounding_envelope_on_cpu():
    """The checking machinery of the CUDA test below, on CPU (where the graph option is ignored,
    so the two envs are the same eager env): teacher-forced differences are exactly 0, and the
    rounding envelope (one step from a 1-ulp change of q) is not: the dynamics under random
    actions and contact amplify one ulp far beyond it."""
    from env_graph_check import KEYS, compare_graphed_eager, within_envelope

    diff = compare_graphed_eager("cpu", num_envs=16, steps=8, teacher_forced=True)
    assert all(diff[k] == 0.0 for k in KEYS) and diff["flags_and_counters_equal"]
    env = diff["envelope"]
    assert env["q"] > 1e-6 and env["obs"] > 1e-5 and env["joint_error"] > 0
    assert within_envelope(diff, 0.0)
    assert not within_envelope({**diff, "q": 2 * env["q"]}, 1e-9)


@pytest.mark.cuda
@pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")
def test_graphed_step_matches_the_eager_step_on_cuda():
    from env_graph_check import KEYS, compare_graphed_eager, within_envelope

    # 20 steps from the same reset; episodes of 6 steps and a 0.1 m termination bound, so
    # masked resets (truncations and terminations) happen inside the graphed step, and an
    # eager reset() at step 10 between replays. Free-running, the two drift apart by rounding
    # (torch's reductions may round differently inside a capture, and one ulp of q grows to
    # ~1e-2 in the observations within a step), so each step is compared from equal states
    # (teacher-forced): within 1e-5 or the one-ulp rounding envelope of that step, flags and
    # counters exactly equal.
    free = compare_graphed_eager("cuda:0", num_envs=64, steps=20)
    print(free)
    assert free["num_graphs"] == 2 and free["static_outputs"]
    assert free["ended"] > free["terminated"] > 0  # both truncations and terminations
    diff = compare_graphed_eager("cuda:0", num_envs=64, steps=20, teacher_forced=True)
    print(diff)
    assert diff["num_graphs"] == 2 and diff["static_outputs"] and diff["flags_and_counters_equal"]
    assert within_envelope(diff, 1e-5), {k: (diff[k], diff["envelope"][k]) for k in KEYS}


class _StaticPointMass:
    """The point-mass env returning static tensors from ``step``, overwritten in place by the
    next step (as ``ImitationEnv`` with ``cuda_graph_step`` does on CUDA)."""

    def __init__(self, **kw) -> None:
        from ppo_point_mass import PointMassEnv

        self.inner = PointMassEnv(**kw)
        self.num_envs, self.obs_dim, self.act_dim, self.device = (self.inner.num_envs, self.inner.obs_dim,
                                                                  self.inner.act_dim, self.inner.device)
        self.out = None

    def reset(self):
        return self.inner.reset()

    def step(self, action):
        out = self.inner.step(action)
        if self.out is None:
            self.out = tuple(x.clone() for x in out[:4]) + ({"final_obs": out[4]["final_obs"].clone(),
                                                              "log": {k: v.clone() for k, v in out[4]["log"].items()}},)
        for d, s in zip(self.out[:4], out[:4]):
            d.copy_(s)
        self.out[4]["final_obs"].copy_(out[4]["final_obs"])
        for k, v in out[4]["log"].items():
            self.out[4]["log"][k].copy_(v)
        return self.out


def test_ppo_trains_alike_on_static_step_outputs():
    from warp_physdiff.policy import Args, train

    # the trainer must copy or clone what it keeps of a step before the next one overwrites it
    args = Args(seed=0, epochs=3, num_steps=8, update_epochs=2, minibatch_size=128, hidden=(16,),
                reset_every_epoch=False, progress_bar=False)
    fresh = train(__import__("ppo_point_mass").PointMassEnv(num_envs=32, horizon=5, seed=1), args)
    static = train(_StaticPointMass(num_envs=32, horizon=5, seed=1), args)
    timing = ("charts/env_steps_per_s", "charts/epoch_time_s")
    assert [{k: v for k, v in m.items() if k not in timing} for m in fresh.metrics] == \
        [{k: v for k, v in m.items() if k not in timing} for m in static.metrics]
    for a, b in zip(fresh.model.parameters(), static.model.parameters()):
        assert torch.equal(a, b)


@pytest.mark.parametrize("flags, read, value", [
    ([], lambda c: c.cuda_graph_step, True),
    (["--no-graph-env-step"], lambda c: c.cuda_graph_step, False),
    (["--observation-kernel"], lambda c: c.observation_kernel, True),
    (["--foot-slip-penalty", "0.5"], lambda c: c.reward.foot_slip_penalty, 0.5),
    (["--foot-skate-penalty", "1.5"], lambda c: c.reward.foot_skate_penalty, 1.5)],
    ids=["graph-env-step-default", "no-graph-env-step", "observation-kernel", "foot-slip-penalty", "foot-skate-penalty"])
def test_train_imitation_cli_env_flags(tmp_path, capsys, flags, read, value):
    import json

    from warp_physdiff.cli import main
    from warp_physdiff.imitation.export import load_policy

    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    _walk(T=20).save(corpus / "motions" / "c0.npz")
    clips = [{"id": "c0", "split": "train", "num_frames": 20, "motion": "motions/c0.npz"}]
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    out = tmp_path / "run"
    argv = ["train-imitation", "--corpus", str(corpus), "--out", str(out), "--device", "cpu", "--num-envs", "4",
            "--num-steps", "2", "--minibatch-size", "8", "--epochs", "1", "--no-progress", *flags]
    assert main(argv) == 0  # on CPU the graphed step is ignored (an eager run); the kernel and the penalty run
    assert "epochs done: 1" in capsys.readouterr().out
    # the checkpoint's env config keeps the setting (a resumed run and the projector read it there)
    _, cfg, _ = load_policy(out / "checkpoints" / "epoch_000001")
    assert read(cfg) == value


def test_train_imitation_cli_fine_tunes_from_another_run(tmp_path, capsys):
    import json

    from warp_physdiff.cli import main
    from warp_physdiff.imitation.export import load_policy

    corpus = tmp_path / "corpus"
    (corpus / "motions").mkdir(parents=True)
    _walk(T=20).save(corpus / "motions" / "c0.npz")
    clips = [{"id": "c0", "split": "train", "num_frames": 20, "motion": "motions/c0.npz"}]
    (corpus / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    common = ["--corpus", str(corpus), "--device", "cpu", "--num-envs", "4", "--num-steps", "2",
              "--minibatch-size", "8", "--no-progress"]
    assert main(["train-imitation", "--out", str(tmp_path / "base"), "--epochs", "2", *common]) == 0
    base = tmp_path / "base" / "checkpoints" / "epoch_000002"
    argv = ["train-imitation", "--out", str(tmp_path / "fine"), "--epochs", "1", "--init-from", str(base),
            "--foot-slip-penalty", "2", "--resume", *common]
    assert main(argv) == 0
    assert "epochs done: 1" in capsys.readouterr().out
    _, cfg, _ = load_policy(tmp_path / "fine" / "checkpoints" / "epoch_000001")
    assert cfg.reward.foot_slip_penalty == 2.0
    assert main(["train-imitation", "--out", str(tmp_path / "x"), "--epochs", "1", "--init-from", str(tmp_path / "no"),
                 *common]) == 2
    assert "init_from: expected a PPO checkpoint folder" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").rglob("epoch_*"))


def test_the_eager_step_rebinds_only_what_the_graphed_step_keeps():
    # the graphed step carries these from replay to replay; any other attribute the step rebinds
    # would be frozen at its capture-time value (the capture also raises on one)
    from warp_physdiff.imitation.graph_step import STEP_REBINDS, attribute_snapshot, rebound_attributes

    env = ImitationEnv(_library(), num_envs=2, config=ImitationEnvConfig(episode_frames=1))
    env.reset()
    before = attribute_snapshot(env)
    env._step(torch.zeros(2, 75), sim_graph=False)  # episode_frames=1: every env is reset too
    assert rebound_attributes(env, before) == STEP_REBINDS


@pytest.mark.cuda
@pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")
def test_ppo_on_the_graphed_cuda_env_matches_the_eager_one():
    from warp_physdiff.policy import Args, train

    # reset_every_epoch (the default) puts an eager reset() between graphed epochs
    args = Args(seed=0, epochs=2, num_steps=4, minibatch_size=24, hidden=(32,), progress_bar=False)
    lib = _library("cuda:0")
    runs = []
    for graphed in (False, True):
        cfg = ImitationEnvConfig(seed=3, episode_frames=3, cuda_graph_step=graphed)
        runs.append(train(ImitationEnv(lib, num_envs=6, config=cfg, device="cuda:0"), args))
    for a, b in zip(*(r.metrics for r in runs)):
        for k in ("charts/mean_reward", "charts/episodes_ended", "env/joint_error_m", "losses/value_loss"):
            assert abs(a[k] - b[k]) <= 1e-5 * max(1.0, abs(a[k])), (k, a[k], b[k])
