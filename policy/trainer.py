"""PPO training loop for vectorized torch environments (everything on the env's device).

The env interface PPO sees
--------------------------
Any object with

* ``num_envs: int``, ``obs_dim: int``, ``act_dim: int``, ``device: torch.device``;
* ``reset() -> obs``: resets every env; ``obs`` is a float32 tensor ``[B, obs_dim]`` on ``device``;
* ``step(action [B, act_dim]) -> (obs, reward, terminated, truncated, info)`` with ``obs``
  ``[B, obs_dim]``, ``reward`` ``[B]`` float32, ``terminated`` and ``truncated`` ``[B]`` bool.
  Envs that ended (either flag) are reset inside ``step`` and ``obs`` is already their first
  observation of the new episode; ``info["final_obs"]`` ``[B, obs_dim]`` is the observation each
  env reached *before* any reset (equal to ``obs`` where nothing ended), which PPO uses to
  bootstrap truncated episodes. ``info["log"]`` (optional) maps names to scalar tensors that are
  averaged over the epoch's steps and logged under ``env/``. The returned tensors may be static
  buffers that the next ``step`` overwrites in place (a CUDA-graphed env): the trainer copies
  what it keeps into its rollout storage or clones it, and reads nothing of a step after the next. Rewards and observations must be
  finite: an env handles its own numerical failures (the trainer raises on a non-finite reward).
* optionally ``state_dict() -> dict`` and ``load_state_dict(dict)``: the env's state (RNG
  streams, counters and, unless ``Args.reset_every_epoch``, its full simulation state), saved
  in checkpoints so that a resumed run continues exactly.

Mini-batches
------------
The paper uses mini-batches of 512 samples from 262,144 per epoch: 3,072 Adam steps per epoch,
each too small to keep a GPU busy. We default to 16,384 samples (16 mini-batches, 96 Adam steps
per epoch over 6 mini-epochs), the size PHC trains the same humanoid task with; the learning
rates below are for that size (ours, untuned).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import torch
from tqdm.auto import tqdm

from .checkpoint import MAX_FILE_BYTES, latest_checkpoint, load_checkpoint, save_checkpoint
from .distributed import Distributed, local_share
from .losses import gae, policy_loss, value_loss
from .networks import ActorCritic, gaussian_log_prob
from .normalizer import ObsNormalizer
from .storage import RolloutStorage

__all__ = ["Args", "Sizes", "VecEnv", "Trainer", "TrainResult", "train", "load_actor_critic"]


class VecEnv(Protocol):
    """The env interface PPO trains (see the module docstring)."""

    num_envs: int
    obs_dim: int
    act_dim: int
    device: torch.device

    def reset(self) -> torch.Tensor: ...

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]: ...


@dataclass
class Args:
    """PPO settings (the paper's where it gives them)."""

    seed: int = 1
    """seed of the trainer's random stream (action noise, mini-batch order) and of network init"""
    epochs: int = 4000
    """total number of epochs (rollout + update) of the run"""
    num_steps: int = 32
    """rollout length T: steps per env per epoch (the paper's 32-frame horizon with 8192 envs)"""
    update_epochs: int = 6
    """mini-epochs: passes over the epoch's samples per update"""
    minibatch_size: int = 16384
    """samples per Adam step; must divide num_envs * num_steps"""
    gamma: float = 0.99
    """discount"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_coef: float = 0.2
    """PPO surrogate clip range"""
    policy_lr: float = 2e-5
    """Adam learning rate of the policy network"""
    value_lr: float = 1e-4
    """Adam learning rate of the value network"""
    adam_eps: float = 1e-5
    """Adam epsilon"""
    max_grad_norm: float = 50.0
    """gradient-norm clip, applied to each network's gradient separately"""
    norm_adv: bool = True
    """normalise advantages per mini-batch"""
    hidden: tuple[int, ...] = (1024, 1024, 512)
    """hidden layer sizes of the policy and of the (separate) value MLP"""
    action_std: float = 0.173
    """fixed standard deviation of the Gaussian policy"""
    obs_clip: float = 5.0
    """clip bound of normalised observations"""
    reset_every_epoch: bool = True
    """reset every env at the start of each epoch (a resume then needs only the env's RNG state)"""
    checkpoint_every: int = 50
    """save a checkpoint every this many epochs (and at the end); 0 saves only at the end"""
    keep_checkpoints: int = 2
    """number of most recent checkpoints kept in the run folder"""
    time_limit_s: float = 0.0
    """stop (with a checkpoint) once this much wall time has passed in this call; 0 = no limit"""
    max_file_bytes: int = MAX_FILE_BYTES
    """bound on each checkpoint file [bytes]"""
    compact_checkpoints: bool = False
    """store Adam's moments as bfloat16 (checkpoints ~35% smaller; a resume is then close, not bitwise)"""
    progress_bar: bool = True
    """show a tqdm progress bar over epochs"""

    def sizes(self, num_envs: int) -> "Sizes":
        """The derived sizes for ``num_envs`` parallel envs (computed here only)."""
        return Sizes.of(self, num_envs)


@dataclass(frozen=True)
class Sizes:
    """Sizes derived from :class:`Args` and the env count."""

    num_envs: int
    """B, parallel envs"""
    batch_size: int
    """T * B samples per epoch"""
    minibatch_size: int
    """samples per Adam step"""
    num_minibatches: int
    """Adam steps per mini-epoch"""

    @staticmethod
    def of(args: Args, num_envs: int) -> "Sizes":
        for name in ("epochs", "num_steps", "update_epochs", "minibatch_size"):
            if getattr(args, name) < 1:
                raise ValueError(f"Args.{name}: expected a positive integer, got {getattr(args, name)!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs!r}")
        batch = num_envs * args.num_steps
        if batch % args.minibatch_size:
            raise ValueError(f"Args.minibatch_size: expected a divisor of num_envs * num_steps = {batch}, "
                             f"got {args.minibatch_size}")
        return Sizes(num_envs, batch, args.minibatch_size, batch // args.minibatch_size)


def _args_from_dict(d: dict) -> Args:
    names = {f.name for f in dataclasses.fields(Args)}
    kw = {k: v for k, v in d.items() if k in names}
    if "hidden" in kw:
        kw["hidden"] = tuple(kw["hidden"])
    return Args(**kw)


def _to_cpu(x: Any) -> Any:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu()
    if isinstance(x, dict):
        return {k: _to_cpu(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_to_cpu(v) for v in x)
    return x


class Trainer:
    """PPO on one env (all envs on one device): :meth:`train_epoch`, :meth:`save`, :meth:`load`.

    Args:
        env: a :class:`VecEnv`.
        args: the settings.
        run_dir: folder for ``checkpoints/`` and TensorBoard logs (``tb/``); None keeps nothing.
        extra: JSON-like data saved in every checkpoint (for example the env's config).
        world: None for one process; a :class:`~.distributed.Distributed` when this process is
            one rank of a ``torch.distributed`` job (every rank runs a Trainer with the same
            ``args`` and an env of the same size; see :mod:`.distributed`). ``Args.minibatch_size``
            is then the global mini-batch and must divide ``num_steps * num_envs * world_size``.
    """

    def __init__(self, env: VecEnv, args: Args, run_dir: str | Path | None = None,
                 extra: dict | None = None, world: Distributed | None = None) -> None:
        self.env, self.args = env, args
        self.world = world
        self.sizes = args.sizes(env.num_envs * (world.world_size if world is not None else 1))
        self.device = torch.device(env.device)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.extra = dict(extra or {})
        torch.manual_seed(args.seed)
        self.model = ActorCritic(env.obs_dim, env.act_dim, args.hidden, args.action_std, args.obs_clip).to(self.device)
        self.optimizer = torch.optim.Adam(
            [{"params": self.model.actor.parameters(), "lr": args.policy_lr},
             {"params": self.model.critic.parameters(), "lr": args.value_lr}],
            eps=args.adam_eps,
        )
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(args.seed)
        self.storage = RolloutStorage(args.num_steps, env.num_envs, env.obs_dim, env.act_dim, self.device)
        self.epoch = 0
        self.global_step = 0
        self.obs: torch.Tensor | None = None
        self.ep_return = torch.zeros(env.num_envs, device=self.device)
        self.ep_len = torch.zeros(env.num_envs, device=self.device)
        self._writer = None
        if world is not None:
            self._init_distributed()

    # -------------------------------------------------------------------------- distributed
    def _init_distributed(self) -> None:
        w, env = self.world, self.env
        mine = torch.tensor([env.num_envs, env.obs_dim, env.act_dim], dtype=torch.int64, device=self.device)
        every = torch.stack(w.all_gather(mine)).cpu()
        if not bool((every == every[0]).all()):
            raise ValueError("env: expected the same num_envs, obs_dim and act_dim on every rank, got "
                             f"{every.tolist()} (rank order)")
        with torch.no_grad():  # same seed gives the same networks; make sure of it
            for t in list(self.model.parameters()) + list(self.model.buffers()):
                w.broadcast(t, 0)
        self._params = list(self.model.actor.parameters()) + list(self.model.critic.parameters())
        self._epoch_stats = ObsNormalizer(env.obs_dim).to(self.device)
        self._global_nonfinite = 0.0

    def _action_noise(self, shape: torch.Size) -> torch.Tensor:
        """Standard normal noise ``[B, A]``; with several ranks, this rank's rows of the noise one
        process would draw for every rank's envs (keeps the trainer's generators equal)."""
        if self.world is None:
            return torch.randn(shape, generator=self.generator, device=self.device)
        B, r = shape[0], self.world.rank
        full = torch.randn((B * self.world.world_size,) + tuple(shape[1:]), generator=self.generator, device=self.device)
        return full[r * B:(r + 1) * B]

    def _merge_observations(self) -> None:
        """Gather every rank's epoch statistics and merge them, in rank order, into the normaliser."""
        es = self._epoch_stats
        packed = torch.cat([es.count.reshape(1), es.mean, es.m2])
        for p in self.world.all_gather(packed):
            self.model.normalizer.merge(p[0], p[1:1 + es.dim], p[1 + es.dim:])
        for b in (es.count, es.mean, es.m2):
            b.zero_()

    def _global_rollout_stats(self, done_returns, done_lengths, done_count, term_count,
                              env_logs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        st, W = self.storage, self.world.world_size
        keys = sorted(env_logs)
        vals = [st.rewards.sum(), (~torch.isfinite(st.rewards)).sum(), done_returns, done_lengths, done_count,
                term_count] + [env_logs[k] for k in keys]
        tot = self.world.all_reduce_sum(torch.stack([torch.as_tensor(v, device=self.device).to(torch.float64)
                                                     for v in vals]))
        n = float(st.num_steps * st.num_envs * W)
        self._global_nonfinite = float(tot[1])
        stats = {
            "charts/mean_reward": tot[0] / n,
            "charts/episodes_ended": tot[4],
            "charts/mean_episode_return": tot[2] / tot[4].clamp_min(1.0),
            "charts/mean_episode_length": tot[3] / tot[4].clamp_min(1.0),
            "charts/terminations_per_env_step": tot[5] / n,
        }
        stats.update({f"env/{k}": tot[6 + i] / (st.num_steps * W) for i, k in enumerate(keys)})
        return stats

    # ------------------------------------------------------------------------------ rollout
    @torch.no_grad()
    def _rollout(self) -> dict[str, torch.Tensor]:
        env, st, model = self.env, self.storage, self.model
        if self.obs is None or self.args.reset_every_epoch:
            self.obs = env.reset()
            self.ep_return.zero_()  # episodes cut by the reset are not counted
            self.ep_len.zero_()
        std = model.actor.std
        done_returns = torch.zeros((), device=self.device)
        done_lengths = torch.zeros((), device=self.device)
        done_count = torch.zeros((), device=self.device)
        term_count = torch.zeros((), device=self.device)
        env_logs: dict[str, torch.Tensor] = {}
        obs = self.obs
        observe = model.normalizer.observe if self.world is None else self._epoch_stats.observe
        for t in range(st.num_steps):
            obs_n = model.normalizer(obs)
            observe(obs)
            mean = model.actor(obs_n)
            noise = self._action_noise(mean.shape)
            action = mean + std * noise
            st.obs[t] = obs_n
            st.actions[t] = action
            st.log_probs[t] = gaussian_log_prob(action, mean, std)
            st.values[t] = model.critic(obs_n)
            obs, reward, terminated, truncated, info = env.step(action)
            st.rewards[t] = reward
            st.terminated[t] = terminated
            st.truncated[t] = truncated
            st.final_values[t] = model.critic(model.normalizer(info["final_obs"]))
            self.ep_return += reward
            self.ep_len += 1
            ended = (terminated | truncated).to(reward.dtype)
            done_returns += (self.ep_return * ended).sum()
            done_lengths += (self.ep_len * ended).sum()
            done_count += ended.sum()
            term_count += terminated.to(reward.dtype).sum()
            self.ep_return *= 1.0 - ended
            self.ep_len *= 1.0 - ended
            for k, v in info.get("log", {}).items():
                env_logs[k] = env_logs.get(k, 0.0) + v.detach().to(torch.float32)
        # an env may return static tensors that its next step overwrites (ImitationEnv with
        # cuda_graph_step): everything above copied what it kept; the last observation is cloned
        self.obs = obs.clone()
        self.next_value = model.critic(model.normalizer(obs))
        if self.world is not None:
            self._merge_observations()
            return self._global_rollout_stats(done_returns, done_lengths, done_count, term_count, env_logs)
        stats = {
            "charts/mean_reward": st.rewards.mean(),
            "charts/episodes_ended": done_count,
            "charts/mean_episode_return": done_returns / done_count.clamp_min(1.0),
            "charts/mean_episode_length": done_lengths / done_count.clamp_min(1.0),
            "charts/terminations_per_env_step": term_count / float(st.num_steps * st.num_envs),
        }
        stats.update({f"env/{k}": v / st.num_steps for k, v in env_logs.items()})
        return stats

    # ------------------------------------------------------------------------------- update
    def _update(self) -> dict[str, torch.Tensor]:
        a, st, sz, model = self.args, self.storage, self.sizes, self.model
        with torch.no_grad():
            adv, ret = gae(st.rewards, st.values, self.next_value, st.terminated, st.truncated,
                           st.final_values, a.gamma, a.gae_lambda)
        flat = st.flat(adv, ret)
        sums = {k: torch.zeros((), device=self.device) for k in
                ("policy_loss", "value_loss", "approx_kl", "clip_fraction", "policy_grad_norm", "value_grad_norm")}
        n = 0
        for _ in range(a.update_epochs):
            perm = torch.randperm(sz.batch_size, generator=self.generator, device=self.device)
            for m in range(sz.num_minibatches):
                idx = perm[m * sz.minibatch_size:(m + 1) * sz.minibatch_size]
                obs_n = flat["obs"][idx]
                mb_adv = flat["advantages"][idx]
                if a.norm_adv:
                    mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std(unbiased=False) + 1e-8)
                new_logp = model.actor.log_prob(obs_n, flat["actions"][idx])
                pl, pinfo = policy_loss(new_logp, flat["log_probs"][idx], mb_adv, a.clip_coef)
                vl = value_loss(model.critic(obs_n), flat["returns"][idx])
                self.optimizer.zero_grad(set_to_none=True)
                (pl + vl).backward()
                pg = torch.nn.utils.clip_grad_norm_(model.actor.parameters(), a.max_grad_norm)
                vg = torch.nn.utils.clip_grad_norm_(model.critic.parameters(), a.max_grad_norm)
                self.optimizer.step()
                for k, v in (("policy_loss", pl), ("value_loss", vl), ("approx_kl", pinfo["approx_kl"]),
                             ("clip_fraction", pinfo["clip_fraction"]), ("policy_grad_norm", pg),
                             ("value_grad_norm", vg)):
                    sums[k] += v.detach()
                n += 1
        out = {f"losses/{k}": v / n for k, v in sums.items()}
        with torch.no_grad():
            var_y = ret.var()
            out["losses/explained_variance"] = 1.0 - (ret - st.values).var() / var_y.clamp_min(1e-8)
        return out

    def _update_distributed(self) -> dict[str, torch.Tensor]:
        """:meth:`_update` for one rank of several (see :mod:`.distributed`)."""
        a, st, sz, model, w = self.args, self.storage, self.sizes, self.model, self.world
        B, M = st.num_envs, sz.minibatch_size
        with torch.no_grad():
            adv, ret = gae(st.rewards, st.values, self.next_value, st.terminated, st.truncated,
                           st.final_values, a.gamma, a.gae_lambda)
        flat = st.flat(adv, ret)
        # weighted sums of this rank's share: policy loss, value loss, approx KL, clip fraction
        sums = torch.zeros(4, device=self.device)
        grad_norms = torch.zeros(2, device=self.device)
        n = 0
        for _ in range(a.update_epochs):
            perm = torch.randperm(sz.batch_size, generator=self.generator, device=self.device)
            for m in range(sz.num_minibatches):
                idx = local_share(perm[m * M:(m + 1) * M], w.rank, B, w.world_size)
                k = int(idx.numel())
                mb_adv = flat["advantages"][idx]
                if a.norm_adv:
                    mu = w.all_reduce_sum(mb_adv.sum().reshape(1))[0] / M
                    var = w.all_reduce_sum(((mb_adv - mu) ** 2).sum().reshape(1))[0] / M
                    mb_adv = (mb_adv - mu) / (var.sqrt() + 1e-8)
                self.optimizer.zero_grad(set_to_none=True)
                if k:
                    obs_n = flat["obs"][idx]
                    new_logp = model.actor.log_prob(obs_n, flat["actions"][idx])
                    pl, pinfo = policy_loss(new_logp, flat["log_probs"][idx], mb_adv, a.clip_coef)
                    vl = value_loss(model.critic(obs_n), flat["returns"][idx])
                    share = k / M
                    (share * (pl + vl)).backward()
                    sums += share * torch.stack([pl.detach(), vl.detach(), pinfo["approx_kl"], pinfo["clip_fraction"]])
                grads = w.all_reduce_sum(torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                                                    for p in self._params]))
                o = 0
                for p in self._params:
                    p.grad = grads[o:o + p.numel()].view_as(p)
                    o += p.numel()
                pg = torch.nn.utils.clip_grad_norm_(model.actor.parameters(), a.max_grad_norm)
                vg = torch.nn.utils.clip_grad_norm_(model.critic.parameters(), a.max_grad_norm)
                self.optimizer.step()
                grad_norms += torch.stack([pg.detach(), vg.detach()])
                n += 1
        w.all_reduce_sum(sums)
        out = {f"losses/{k}": sums[i] / n for i, k in enumerate(("policy_loss", "value_loss", "approx_kl", "clip_fraction"))}
        out["losses/policy_grad_norm"] = grad_norms[0] / n
        out["losses/value_grad_norm"] = grad_norms[1] / n
        with torch.no_grad():
            r64, d64 = ret.reshape(-1).to(torch.float64), (ret - st.values).reshape(-1).to(torch.float64)
            mom = w.all_reduce_sum(torch.stack([r64.sum(), (r64 * r64).sum(), d64.sum(), (d64 * d64).sum()]))
            N = float(sz.batch_size)
            var_y = (mom[1] - mom[0] ** 2 / N) / max(N - 1.0, 1.0)
            var_d = (mom[3] - mom[2] ** 2 / N) / max(N - 1.0, 1.0)
            out["losses/explained_variance"] = 1.0 - var_d / var_y.clamp_min(1e-8)
        return out

    def train_epoch(self) -> dict[str, float]:
        """One epoch: rollout of T steps in every env, then the PPO update; returns its metrics.

        With several ranks every rank calls it (it is collective) and gets the global metrics.
        """
        t0 = time.perf_counter()
        stats = self._rollout()
        if self.world is None:
            finite = bool(torch.isfinite(self.storage.rewards).all())
        else:
            finite = self._global_nonfinite == 0.0
        if not finite:
            raise RuntimeError(f"epoch {self.epoch}: the env returned a non-finite reward")
        t1 = time.perf_counter()
        stats.update(self._update() if self.world is None else self._update_distributed())
        self.model.normalizer.sync()
        self.epoch += 1
        self.global_step += self.sizes.batch_size
        metrics = {k: float(v) for k, v in stats.items()}
        t2 = time.perf_counter()
        metrics["charts/env_steps_per_s"] = self.sizes.batch_size / max(t1 - t0, 1e-9)
        metrics["charts/epoch_time_s"] = t2 - t0
        metrics["charts/policy_lr"] = self.optimizer.param_groups[0]["lr"]
        return metrics

    # --------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything a resume needs, as tensors and JSON-like values.

        With several ranks it is collective: the per-rank parts (env state, last observation,
        open episodes' returns) are gathered to rank 0 under ``ranks`` (a list in rank order,
        None on the other ranks), with ``world_size``; the rest is the same on every rank.
        """
        rng = {"generator": self.generator.get_state(), "torch": torch.get_rng_state()}
        if self.device.type == "cuda":
            rng["cuda"] = torch.cuda.get_rng_state(self.device)
        keep_obs = not self.args.reset_every_epoch
        state = {
            "kind": "warp_physdiff.policy.ppo",
            "args": dataclasses.asdict(self.args),
            "model_config": {"obs_dim": self.model.obs_dim, "act_dim": self.model.act_dim,
                             "hidden": list(self.model.hidden), "action_std": self.args.action_std,
                             "obs_clip": self.args.obs_clip},
            "model": dict(self.model.state_dict()),
            "optimizer": self._optimizer_state(),
            "rng": rng,
            "epoch": self.epoch,
            "global_step": self.global_step,
            "env": self.env.state_dict() if hasattr(self.env, "state_dict") else None,
            "obs": self.obs if keep_obs else None,
            "ep_return": self.ep_return,
            "ep_len": self.ep_len,
            "extra": self.extra,
        }
        if self.world is not None:
            mine = {k: state.pop(k) for k in ("env", "obs", "ep_return", "ep_len")}
            state.update(env=None, obs=None, ep_return=None, ep_len=None)
            state["world_size"] = self.world.world_size
            state["ranks"] = self.world.gather_object(_to_cpu(mine))
        return state

    def _optimizer_state(self) -> dict:
        sd = self.optimizer.state_dict()
        if self.args.compact_checkpoints:
            # bfloat16 keeps float32's range (Adam's second moments reach 1e-12 and below, which
            # float16 would flush to 0); Optimizer.load_state_dict casts back to the parameters' dtype
            sd["state"] = {k: {n: (v.to(torch.bfloat16) if n in ("exp_avg", "exp_avg_sq") else v)
                               for n, v in st.items()} for k, st in sd["state"].items()}
        return sd

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (tensors are moved to the trainer's device)."""
        self._check_networks(state, "state")
        ws, mine_ws = int(state.get("world_size", 1)), (self.world.world_size if self.world is not None else 1)
        if ws != mine_ws:
            raise ValueError(f"state: the checkpoint was written by {ws} rank(s), this run has {mine_ws}; resume with "
                             f"the same number of processes (torchrun --nproc_per_node {ws}), or start a new run "
                             "from its networks (load_actor_critic)")
        if "ranks" in state:
            state = {**state, **state["ranks"][self.world.rank if self.world is not None else 0]}
        gen = state["rng"]["generator"]
        if gen.numel() != self.generator.get_state().numel():
            saved = "cuda" if "cuda" in state["rng"] else "cpu"
            raise ValueError(f"state: the checkpoint's action-noise generator was saved on a {saved} device and "
                             f"cannot be restored on this trainer's {self.device.type} device; resume on a "
                             f"{saved} device, or start a new run from its networks (load_actor_critic)")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["rng"]["generator"].cpu())
        torch.set_rng_state(state["rng"]["torch"].cpu())
        if "cuda" in state["rng"] and self.device.type == "cuda":
            torch.cuda.set_rng_state(state["rng"]["cuda"].cpu(), self.device)
        self.epoch, self.global_step = int(state["epoch"]), int(state["global_step"])
        if state["env"] is not None:
            if not hasattr(self.env, "load_state_dict"):
                raise ValueError("state: the checkpoint holds an env state but the env has no load_state_dict")
            self.env.load_state_dict(state["env"])
        self.obs = state["obs"].to(self.device) if state["obs"] is not None else None
        self.ep_return.copy_(state["ep_return"])
        self.ep_len.copy_(state["ep_len"])

    def save(self) -> Path:
        """Write a checkpoint ``run_dir/checkpoints/epoch_NNNNNN`` and prune old ones.

        With several ranks it is collective and only rank 0 writes (``run_dir`` must be the same
        folder, on a file system every rank sees, for a resume); every rank returns the path once
        it is written.
        """
        if self.run_dir is None:
            raise ValueError("run_dir: a checkpoint needs a run folder; the trainer was made without one")
        ckdir = self.run_dir / "checkpoints"
        folder = ckdir / f"epoch_{self.epoch:06d}"
        state = self.state_dict()
        if self.world is not None and not self.world.is_main:
            self.world.barrier()
            return folder
        path = save_checkpoint(folder, state, self.args.max_file_bytes)
        olds = sorted(p for p in ckdir.glob("epoch_*") if p.is_dir())
        for p in olds[:-max(1, self.args.keep_checkpoints)]:
            import shutil
            shutil.rmtree(p, ignore_errors=True)
        if self.world is not None:
            self.world.barrier()
        return path

    def load(self, folder: str | Path) -> None:
        """Resume from a checkpoint folder."""
        self.load_state_dict(load_checkpoint(folder, map_location=self.device))

    def load_networks(self, folder: str | Path) -> None:
        """Start from the networks of a PPO checkpoint folder (policy, value function and
        observation normaliser; from any device): a fine-tune, not a resume. The optimizer, the
        random streams, the env and the counters stay this trainer's own (epoch 0)."""
        state = load_checkpoint(folder, map_location=self.device)
        self._check_networks(state, f"init_from: {folder}")
        self.model.load_state_dict(state["model"])

    def _check_networks(self, state: dict[str, Any], what: str) -> None:
        """Raise unless ``state`` is a PPO checkpoint with this trainer's network shapes."""
        if state.get("kind") != "warp_physdiff.policy.ppo":
            raise ValueError(f"{what}: expected a PPO checkpoint, got kind {state.get('kind')!r}")
        mc = state["model_config"]
        if (mc["obs_dim"], mc["act_dim"], tuple(mc["hidden"])) != (self.model.obs_dim, self.model.act_dim, self.model.hidden):
            raise ValueError(f"{what}: checkpoint networks are obs_dim={mc['obs_dim']}, act_dim={mc['act_dim']}, "
                             f"hidden={tuple(mc['hidden'])}; this trainer has {self.model.obs_dim}, "
                             f"{self.model.act_dim}, {self.model.hidden}")

    # ------------------------------------------------------------------------------ logging
    def _log(self, metrics: dict[str, float]) -> None:
        if self.run_dir is None or (self.world is not None and not self.world.is_main):
            return
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.epoch)
        for k, v in metrics.items():
            if math.isfinite(v):
                self._writer.add_scalar(k, v, self.epoch)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclass
class TrainResult:
    """What :func:`train` returns."""

    model: ActorCritic
    """the trained normaliser, policy and value network"""
    metrics: list[dict[str, float]] = field(default_factory=list)
    """per-epoch metrics of this call"""
    checkpoint: Path | None = None
    """the last checkpoint written (None without a run folder)"""
    epoch: int = 0
    """epochs done in total (including those before a resume)"""
    stopped_early: bool = False
    """stopped before ``args.epochs`` by the time limit or a SIGINT / SIGTERM (with a checkpoint)"""


def check_init_from(init_from: str | Path | None) -> None:
    """Raise a clear error unless ``init_from`` is None or an existing folder (checked before any work)."""
    if init_from is not None and not Path(init_from).is_dir():
        raise ValueError(f"init_from: expected a PPO checkpoint folder, got {str(init_from)!r} (no such folder)")


@contextmanager
def _stop_on_signals():
    """While inside, the first SIGINT or SIGTERM only asks the loop to stop (``flag["stop"]``);
    a second SIGINT interrupts as usual. Handlers are installed from the main thread only and
    restored on exit."""
    flag = {"stop": False}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def ask(signum, frame):
        if flag["stop"] and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag["stop"] = True
        print(f"ppo: {signal.Signals(signum).name} received: stopping after this epoch with a checkpoint "
              "(press Ctrl-C again to interrupt now)", flush=True)

    old = {s: signal.signal(s, ask) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def train(env: VecEnv, args: Args, run_dir: str | Path | None = None, resume: bool = False,
          progress_fn: Callable[[int, dict[str, float]], None] | None = None,
          extra: dict | None = None, world: Distributed | None = None,
          init_from: str | Path | None = None) -> TrainResult:
    """Train PPO on ``env`` until ``args.epochs`` epochs are done (or ``args.time_limit_s`` passes,
    or a SIGINT / SIGTERM arrives: the epoch under way finishes and a checkpoint is written first;
    a second SIGINT interrupts at once).

    Args:
        env: a :class:`VecEnv`.
        args: PPO settings.
        run_dir: where checkpoints and TensorBoard logs go (None: nothing is written).
        resume: continue from the latest checkpoint in ``run_dir`` when there is one.
        progress_fn: called after each epoch with (epochs done, that epoch's metrics).
        extra: JSON-like data saved in the checkpoints (for example the env's config).
        world: None for one process; this process's :class:`~.distributed.Distributed` when it is
            one rank of a ``torch.distributed`` job (every rank calls ``train`` alike; metrics and
            ``progress_fn`` are global on every rank; rank 0 alone writes checkpoints and logs).
        init_from: a PPO checkpoint folder whose networks start a new run
            (:meth:`Trainer.load_networks`: a fine-tune, e.g. with another reward). With ``resume``
            and a checkpoint already in ``run_dir``, the run resumes from that one instead, so
            the same command continues a fine-tune chunk after chunk.
    """
    check_init_from(init_from)
    trainer = Trainer(env, args, run_dir, extra, world)
    ck = None
    if resume:
        if run_dir is None:
            raise ValueError("resume: needs run_dir")
        ck = latest_checkpoint(Path(run_dir) / "checkpoints")
        if ck is not None:
            trainer.load(ck)
    if ck is None and init_from is not None:
        trainer.load_networks(init_from)
    result = TrainResult(trainer.model, epoch=trainer.epoch)
    start = time.perf_counter()
    main = world is None or world.is_main
    bar = tqdm(total=args.epochs, initial=trainer.epoch, disable=not (args.progress_bar and main), desc="ppo",
               unit="epoch")
    with _stop_on_signals() as signalled:
        try:
            while trainer.epoch < args.epochs:
                metrics = trainer.train_epoch()
                result.metrics.append(metrics)
                trainer._log(metrics)
                bar.update(1)
                bar.set_postfix(reward=f"{metrics['charts/mean_reward']:.3f}")
                if progress_fn is not None:
                    progress_fn(trainer.epoch, metrics)
                out_of_time = args.time_limit_s > 0 and time.perf_counter() - start > args.time_limit_s
                stop = (out_of_time and (world is None or world.is_main)) or signalled["stop"]
                if world is not None:  # every rank stops with rank 0's clock or any rank's signal
                    stop = bool(world.all_reduce_max(torch.tensor([float(stop)], device=trainer.device))[0] > 0)
                due = args.checkpoint_every > 0 and trainer.epoch % args.checkpoint_every == 0
                if run_dir is not None and (due or stop or trainer.epoch == args.epochs):
                    result.checkpoint = trainer.save()
                if stop:
                    result.stopped_early = trainer.epoch < args.epochs
                    break
        finally:
            bar.close()
            trainer.close()
    result.epoch = trainer.epoch
    return result


def load_actor_critic(folder: str | Path, device: str | torch.device = "cpu") -> tuple[ActorCritic, dict]:
    """The trained :class:`ActorCritic` of a PPO checkpoint folder, and the checkpoint's ``extra``."""
    state = load_checkpoint(folder, map_location=device)
    if state.get("kind") != "warp_physdiff.policy.ppo":
        raise ValueError(f"folder: {folder} is not a PPO checkpoint (kind {state.get('kind')!r})")
    mc = state["model_config"]
    model = ActorCritic(mc["obs_dim"], mc["act_dim"], tuple(mc["hidden"]), mc["action_std"], mc["obs_clip"])
    model.load_state_dict(state["model"])
    return model.to(device).eval(), state.get("extra", {})
