"""The whole-clip tracking rollout shared by :class:`~.projector.PhysicsProjector` and the
imitation evaluation: every clip from its first frame to its last, one env each, failed envs reset
onto the reference at the frame where they failed (as UHC does) and continuing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..body import skeleton
from ..body.spec import BodySpec
from ..motion.motion import Motion
from ..policy import ActorCritic
from .env import ACT_DIM, NUM_JOINT_ACTIONS, ImitationEnv, ImitationEnvConfig
from .graph_step import EnvGraphs
from .library import MotionLibrary
from .training import torch_device

__all__ = ["SIM_FPS", "TrackingLoop", "TrackingRollout", "track_clips"]

SIM_FPS = 30.0
"""The policy's rate [Hz]: references are tracked at it."""


@dataclass
class TrackingRollout:
    """What :func:`track_clips` returns, one entry per input clip.

    Attributes:
        simulated: the simulated motions at 30 fps, each with its reference's length.
        failed_frames: frames (30 fps) where the humanoid failed and was reset.
        joint_error: per clip, the env's mean joint position error [m] at frames 1..T-1, (T-1,).
        residual_wrench: per clip, the world root wrench applied over each step [N, N m], (T, 6)
            (row 0, the start, is zero).
    """

    simulated: list[Motion]
    failed_frames: list[np.ndarray]
    joint_error: list[np.ndarray]
    residual_wrench: list[np.ndarray]


@torch.no_grad()
def track_clips(motions: list[Motion], policy: ActorCritic | None, env_config: ImitationEnvConfig,
                body: BodySpec, device: str, deterministic: bool = True, seed: int = 0,
                residual: bool = True, cuda_graph: bool = False) -> TrackingRollout:
    """Track 30 fps references (each >= 2 frames) with ``policy`` (None: zero actions).

    ``residual=False`` zeroes the policy's 6 residual-wrench components. ``cuda_graph``: on a
    CUDA device, replay each control step as one CUDA graph (see :class:`TrackingLoop`).
    """
    return TrackingLoop(motions, policy, env_config, body, device, deterministic, seed, residual, cuda_graph).run()


class TrackingLoop:
    """One whole-clip tracking rollout (:func:`track_clips`), step by step, on the device.

    Every control step (:meth:`step`) is device work only, with no host synchronisation and no
    host-to-device copy: observation -> policy action -> ``env._step_no_reset`` -> failure check
    and reset onto the reference at that frame (masked, as UHC does) -> recording of the
    simulated ``q``, failures, joint errors and root wrenches into preallocated ``(T, B, ...)``
    device buffers at the frame index ``t``, a (1,) int64 device tensor incremented in place.
    :meth:`run` syncs once, at the end, to build the motions.

    The observation is computed once per step, after the resets (the env's own one in
    ``step_no_reset`` is skipped): a reset rewrites only the envs it resets and recomputes every
    env's body poses from the same ``q, qd`` with the same kernel, so the envs not reset observe
    exactly what ``step_no_reset`` would have returned them (0 where the simulation is
    non-finite). The one difference: an observation that is non-finite while the simulated
    state, reward and joint error are all finite (a float overflow) no longer counts as a
    failure; such an env simply goes on.

    With ``cuda_graph`` on a CUDA device and a deterministic policy (or none), the control step
    is one CUDA graph replay (:class:`~warp_physdiff.imitation.graph_step.EnvGraphs`): the first
    step runs eagerly as the warm-up, the two graphs (one per simulator buffer order) are
    captured at steps 2 and 3 and replayed from then on. Sampled actions (``deterministic=False``)
    draw from a torch generator and stay eager. On CPU ``cuda_graph`` is ignored. :meth:`restart`
    runs the loop again on motions of the same lengths, with its env, buffers and graphs.

    Args: as :func:`track_clips`.
    """

    def __init__(self, motions: list[Motion], policy: ActorCritic | None, env_config: ImitationEnvConfig,
                 body: BodySpec, device: str, deterministic: bool = True, seed: int = 0,
                 residual: bool = True, cuda_graph: bool = False) -> None:
        if not isinstance(cuda_graph, bool):
            raise ValueError(f"cuda_graph: expected a bool, got {cuda_graph!r}")
        self.motions = list(motions)
        self.body = body
        n = len(motions)
        lib = MotionLibrary(motions, device=torch_device(device), offsets=body.offsets)
        self.env = env = ImitationEnv(lib, num_envs=n, config=env_config.for_tracking(), body=body, device=device)
        dev = env.device
        self.policy = policy.to(dev) if policy is not None else None
        self.deterministic = deterministic
        self.residual = residual
        self.seed = seed
        self.gen = torch.Generator(device=dev)
        self.clips = torch.arange(n, device=dev)
        self.lengths = lib.clip_length
        self.num_frames = max(m.num_frames for m in motions)
        T = self.num_frames
        self.q_rec = torch.zeros(T, n, env.model.nq, device=dev)
        self.fail_rec = torch.zeros(T, n, dtype=torch.bool, device=dev)
        self.err_rec = torch.zeros(T, n, device=dev)
        self.wrench_rec = torch.zeros(T, n, 6, device=dev)
        self._zero_action = torch.zeros(n, ACT_DIM, device=dev)
        self._zero_wrench = torch.zeros(n, ACT_DIM - NUM_JOINT_ACTIONS, device=dev)
        self._start_frames = torch.zeros(n, dtype=torch.int64, device=dev)
        self.obs = torch.zeros(n, env.obs_dim, device=dev)
        """the observation the next step acts on, updated in place"""
        self._zero_obs = torch.zeros_like(self.obs)
        self.t = torch.ones((1,), dtype=torch.int64, device=dev)
        """the frame the next step reaches, (1,) int64 on the device"""
        use_graph = cuda_graph and dev.type == "cuda" and (deterministic or policy is None)
        self.graphs = EnvGraphs(env, "ProjectorConfig.cuda_graph") if use_graph else None
        self._start()

    def _start(self) -> None:
        """Every env on its clip's first frame (lifted), the records and ``t`` reset (device work)."""
        env = self.env
        self.gen.manual_seed(self.seed)
        for buf in (self.q_rec, self.fail_rec, self.err_rec, self.wrench_rec):
            buf.zero_()
        self.obs.copy_(env.reset_to(self.clips, self._start_frames, lift=True))
        self.q_rec[0] = env.state.torch().q
        self.t.fill_(1)
        self.steps_done = 0

    def lengths_match(self, motions: list[Motion]) -> bool:
        """Whether ``motions`` have this loop's number of clips and their lengths (see :meth:`restart`)."""
        return [m.num_frames for m in motions] == [m.num_frames for m in self.motions]

    @torch.no_grad()
    def restart(self, motions: list[Motion]) -> None:
        """A new rollout of ``motions`` (as many as before, each with the same length and fps) on
        this loop's env, buffers and graphs: their reference data is copied into the library's
        tensors in place, so captured graphs stay valid and are replayed without a new capture."""
        if not self.lengths_match(motions):
            raise ValueError(f"motions: expected {len(self.motions)} motions of lengths "
                             f"{[m.num_frames for m in self.motions]}, got {[m.num_frames for m in motions]}")
        self.env.library.refill(list(motions))
        self.motions = list(motions)
        self._start()

    def _control_step(self, sim_graph: bool) -> None:
        env, t = self.env, self.t
        if self.policy is None:
            action = self._zero_action
        else:
            action = self.policy.act(self.obs, deterministic=self.deterministic, generator=self.gen)
        if not self.residual:
            action = torch.cat([action[:, :NUM_JOINT_ACTIONS], self._zero_wrench], -1)
        # one observation per step, after the resets (see the class docstring)
        _, _, terminated, _, info = env._step_no_reset(action, sim_graph=sim_graph, observe=False)
        self.err_rec.index_copy_(0, t, info["joint_error"][None])
        self.wrench_rec.index_copy_(0, t, env._ctrl.root_wrench[None])  # the world wrench applied over this step
        fail = terminated & (t < self.lengths)
        # failed envs go back onto the reference at this frame and continue
        env.reset_envs(fail, self.clips, t.expand(env.num_envs), lift=True)
        obs = env.observation()
        # 0 where the simulation is non-finite and the env was not reset (past its clip's end)
        obs = torch.where((info["nonfinite"] & ~fail)[:, None], self._zero_obs, obs)
        self.q_rec.index_copy_(0, t, env.state.torch().q[None])
        self.fail_rec.index_copy_(0, t, fail[None])
        self.obs.copy_(obs)
        t.add_(1)

    @torch.no_grad()
    def step(self) -> None:
        """One control step of every env (a graph replay when graphed; see the class docstring)."""
        if self.steps_done >= self.num_frames - 1:
            raise ValueError(f"TrackingLoop.step: all {self.num_frames - 1} steps are done")
        if self.graphs is None:
            self._control_step(sim_graph=True)
        elif not self.graphs.warm:
            self.graphs.warm_up(lambda: self._control_step(sim_graph=False))
        else:
            self.graphs.replay(lambda: self._control_step(sim_graph=False), lambda out: None)
        self.steps_done += 1

    @torch.no_grad()
    def run(self) -> TrackingRollout:
        """Step to the last frame, then sync once and return the rollout."""
        while self.steps_done < self.num_frames - 1:
            self.step()
        return self.result()

    def result(self) -> TrackingRollout:
        """The rollout, once every step is done (one host sync)."""
        if self.steps_done < self.num_frames - 1:
            raise ValueError(f"TrackingLoop.result: expected all {self.num_frames - 1} steps done (run()), "
                             f"got {self.steps_done}")
        body = self.body
        q_np = self.q_rec.cpu().numpy().astype(np.float64)
        fail_np = self.fail_rec.cpu().numpy()
        err_np = self.err_rec.cpu().numpy()
        w_np = self.wrench_rec.cpu().numpy().astype(np.float64)
        out = TrackingRollout([], [], [], [])
        for i, m in enumerate(self.motions):
            L = m.num_frames
            q = q_np[:L, i]
            local_dfs = np.concatenate([q[:, None, 3:7], q[:, 7:].reshape(L, 23, 4)], 1)
            out.simulated.append(Motion(SIM_FPS, q[:, :3], local_dfs[:, skeleton.SMPL_TO_DFS], body.offsets,
                                        m.name, dict(m.meta)))
            out.failed_frames.append(np.flatnonzero(fail_np[:L, i]))
            out.joint_error.append(err_np[1:L, i])
            out.residual_wrench.append(w_np[:L, i])
        return out
