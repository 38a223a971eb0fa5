"""Distributed PPO test worker (run with ``torchrun --nproc_per_node 2``) and its env.

``CounterPointMassEnv`` is the point mass of ``ppo_point_mass.py`` with a counter-based random
stream: the start of env ``e`` in its episode ``k`` is a hash of ``(seed, e, k)``, so two ranks
with envs ``0..B-1`` and ``B..2B-1`` (``env_id_offset``) step exactly the envs one process steps
with ``2B``. The worker trains it on every rank and rank 0 writes what it got to ``--out``:

* ``straight.pt``: parameters and metrics after ``--epochs`` epochs;
* ``resumed.pt``: the same run stopped after ``--epochs - 1`` epochs with a checkpoint in
  ``--out/run`` and resumed (new env objects, their state from the checkpoint) to ``--epochs``;
* ``warp.pt`` (with ``--warp``): parameters and metrics of PPO on the Warp ``ImitationEnv``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ppo_point_mass import PointMassEnv  # noqa: E402
from warp_physdiff.policy import Args, exit_process, init_distributed, train  # noqa: E402

_MASK = 0xFFFFFFFF


def _hash(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer mixer on int64 tensors (products stay below 2^63)."""
    for _ in range(3):
        x = ((x ^ (x >> 16)) * 0x45D9F3B) & _MASK
    return x ^ (x >> 16)


class CounterPointMassEnv(PointMassEnv):
    """Point mass reaching a random target (``ppo_point_mass.py``) with batch-invariant draws."""

    def __init__(self, num_envs: int = 16, horizon: int = 5, seed: int = 0, env_id_offset: int = 0,
                 device: str = "cpu") -> None:
        super().__init__(num_envs, horizon, seed, device)
        self.seed = seed
        self.env_ids = torch.arange(num_envs, dtype=torch.int64, device=self.device) + env_id_offset
        self.episode = torch.zeros(num_envs, dtype=torch.int64, device=self.device)

    def _uniform(self) -> torch.Tensor:
        """``[B, 4]`` uniforms in [0, 1) of each env's current episode."""
        k = torch.arange(4, dtype=torch.int64, device=self.device)
        key = (self.seed * 0x9E3779B1 + self.env_ids[:, None] * 0x85EBCA6B + self.episode[:, None] * 0xC2B2AE35
               + k * 0x27D4EB2F) & _MASK
        return (_hash(key) & 0xFFFFFF).to(torch.float32) / float(1 << 24)

    def _reset_mask(self, mask: torch.Tensor) -> None:
        self.episode = self.episode + mask.to(torch.int64)
        u = self._uniform() * 2 - 1
        m = mask[:, None]
        self.x = torch.where(m, u[:, :2], self.x)
        self.g = torch.where(m, u[:, 2:], self.g)
        self.t = torch.where(mask, torch.zeros_like(self.t), self.t)

    def state_dict(self) -> dict:
        return {"episode": self.episode.clone(), "x": self.x.clone(), "g": self.g.clone(), "t": self.t.clone()}

    def load_state_dict(self, s: dict) -> None:
        self.episode, self.x, self.g, self.t = (s[k].to(self.device) for k in ("episode", "x", "g", "t"))


SMALL = Args(seed=3, epochs=3, num_steps=8, update_epochs=2, minibatch_size=32, hidden=(32, 32),
             policy_lr=1e-3, value_lr=1e-3, checkpoint_every=0, progress_bar=False, reset_every_epoch=False)
"""PPO settings of the point-mass comparison (2 x 8 envs x 8 steps = 128 samples, 4 mini-batches)."""


def _result(res) -> dict:
    return {"params": {k: v.detach().cpu().clone() for k, v in res.model.state_dict().items()},
            "metrics": res.metrics, "epoch": res.epoch}


def _warp(world, envs_per_rank: int, epochs: int) -> dict:
    from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig
    from warp_physdiff.imitation.library import MotionLibrary
    from test_imitation_env import _still, _walk  # the synthetic clips of the env's own tests

    lib = MotionLibrary([_walk(), _still()])
    offset = 0 if world is None else world.rank * envs_per_rank
    env = ImitationEnv(lib, num_envs=envs_per_rank, config=ImitationEnvConfig(seed=5, episode_frames=6,
                                                                             env_id_offset=offset))
    args = Args(seed=2, epochs=epochs, num_steps=6, update_epochs=1, minibatch_size=12, hidden=(32,),
                checkpoint_every=0, progress_bar=False)
    return _result(train(env, args, world=world))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--num-envs", type=int, default=8, help="envs per rank")
    p.add_argument("--epochs", type=int, default=SMALL.epochs)
    p.add_argument("--warp", action="store_true")
    a = p.parse_args()
    torch.set_num_threads(1)
    world = init_distributed("gloo")
    out = Path(a.out)
    B, off = a.num_envs, world.rank * a.num_envs
    args = dataclasses.replace(SMALL, epochs=a.epochs)
    results = {"straight": _result(train(CounterPointMassEnv(B, seed=1, env_id_offset=off), args, world=world))}
    run = out / "run"
    train(CounterPointMassEnv(B, seed=1, env_id_offset=off), dataclasses.replace(args, epochs=a.epochs - 1),
          run_dir=run, world=world)
    resumed = train(CounterPointMassEnv(B, seed=1, env_id_offset=off), args, run_dir=run, resume=True, world=world)
    results["resumed"] = _result(resumed)
    if a.warp:
        results["warp"] = _warp(world, 2, 2)
    if world.is_main:
        for k, v in results.items():
            torch.save(v, out / f"{k}.pt")
    world.barrier()
    return 0


if __name__ == "__main__":
    exit_process(main())  # leaves the job and skips the teardown where a gloo rank now and then aborts
