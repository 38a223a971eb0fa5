""":class:`PhysicsProjector`: PhysDiff's physics projection of kinematic motions.

Each motion is imitated by the trained policy in its own env (all motions of a batch in parallel
on one device): the humanoid starts on the motion's first frame, lifted clear of the ground, with
finite-difference velocities, and the policy tracks the motion frame by frame at 30 Hz. When
the humanoid fails (mean joint position error over the env's ``termination_distance``, or a
non-finite simulation) it is reset onto the reference at that frame and goes on, so the output
always has the input's length and fps. Motions at another fps are resampled to 30 fps for the
simulation (linear root, slerp rotations) and back.

The input's joint rotations are played on the simulated body (its rest offsets; world joint
positions are recomputed on them). The result's motions are the simulated ones (root and local
rotations on the simulated body's skeleton, SMPL order); each also carries ``meta["physics_success"]`` (no failure) and
``meta["physics_failed_frames"]`` (frames, at the input's fps, where it was reset).

Without a policy (``policy=None``) the projector tracks with zero actions: PD targets on the
reference, no residual wrench -- a baseline for tests and comparisons, not PhysDiff's projection.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..body import skeleton
from ..body.spec import BodySpec, default_body
from ..motion import rotations as rot
from ..motion.motion import Motion
from ..motion.ops import resample
from ..policy import ActorCritic
from .env import ACT_DIM, ImitationEnv, ImitationEnvConfig
from .export import SHIPPED_POLICY, load_policy
from .library import MotionLibrary
from .training import torch_device

__all__ = ["ProjectorConfig", "ProjectionResult", "PhysicsProjector"]

SIM_FPS = 30.0


@dataclass(frozen=True)
class ProjectorConfig:
    """Settings of :class:`PhysicsProjector`."""

    batch_size: int = 1024
    """motions simulated in parallel (one env each); more are done in batches"""
    deterministic: bool = True
    """act with the policy's mean (True) or sample from it"""
    seed: int = 0
    """seed of the action noise when not deterministic"""


@dataclass
class ProjectionResult:
    """What :meth:`PhysicsProjector.project_with_info` returns."""

    motions: list[Motion]
    """the simulated motions, each with the input's length and fps"""
    success: np.ndarray
    """(M,) bool: the humanoid never failed"""
    failed_frames: list[list[int]] = field(default_factory=list)
    """per motion, the frames (input fps) where it failed and was reset onto the reference"""
    joint_error: np.ndarray | None = None
    """(M,) mean joint position error to the input over all frames [m]"""


class PhysicsProjector:
    """Project kinematic motions onto physically simulated ones (see the module docstring).

    Args:
        policy: a trained :class:`ActorCritic` (moved to ``device``), a folder written by
            ``export-policy`` (default: the policy shipped in ``assets/imitation``), a PPO
            checkpoint folder or training run folder, or None (zero actions).
        env_config: the env settings the policy was trained with (read from the folder when
            ``policy`` is one; default otherwise).
        body: the simulated humanoid.
        device: "cpu" or "cuda:0".
        config: batch size and action mode.
    """

    def __init__(self, policy: ActorCritic | str | Path | None = SHIPPED_POLICY, env_config: ImitationEnvConfig | None = None,
                 body: BodySpec | None = None, device: str = "cpu", config: ProjectorConfig = ProjectorConfig()) -> None:
        self.device = device
        self.body = body or default_body()
        self.config = config
        if config.batch_size < 1:
            raise ValueError(f"ProjectorConfig.batch_size: expected a positive integer, got {config.batch_size}")
        self.policy_info: dict = {}
        if isinstance(policy, (str, Path)):
            policy, loaded_cfg, self.policy_info = load_policy(policy, device="cpu")
            if env_config is None:
                env_config = loaded_cfg
        self.env_config = env_config or ImitationEnvConfig()
        self.policy = policy
        if policy is not None:
            if not isinstance(policy, ActorCritic):
                raise ValueError(f"policy: expected an ActorCritic, a checkpoint folder or None, got {type(policy).__name__}")
            if policy.act_dim != ACT_DIM:
                raise ValueError(f"policy: expected act_dim {ACT_DIM}, got {policy.act_dim}")

    def project(self, motions: list[Motion]) -> list[Motion]:
        """The simulated motions (same length and fps as each input)."""
        return self.project_with_info(motions).motions

    def project_with_info(self, motions: list[Motion]) -> ProjectionResult:
        """Simulated motions with per-motion success flags, failure frames and joint errors."""
        if not isinstance(motions, (list, tuple)) or not motions:
            raise ValueError("motions: expected a non-empty list of Motion")
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise ValueError(f"motions[{i}]: expected a Motion, got {type(m).__name__}")
        out: list[Motion] = []
        success, failed, errors = [], [], []
        bs = self.config.batch_size
        for a in range(0, len(motions), bs):
            r = self._project_batch(list(motions[a:a + bs]))
            out += r.motions
            success.append(r.success)
            failed += r.failed_frames
            errors.append(r.joint_error)
        return ProjectionResult(out, np.concatenate(success), failed, np.concatenate(errors))

    @torch.no_grad()
    def _project_batch(self, motions: list[Motion]) -> ProjectionResult:
        sim_in = [m if abs(m.fps - SIM_FPS) < 1e-9 else resample(m, SIM_FPS) for m in motions]
        # a 1-frame motion is simulated for one step (the library needs 2 frames)
        sim_in = [m if m.num_frames >= 2 else resample(m, SIM_FPS, 2) for m in sim_in]
        n = len(sim_in)
        lib = MotionLibrary(sim_in, device=torch_device(self.device), offsets=self.body.offsets)
        env = ImitationEnv(lib, num_envs=n, config=self.env_config, body=self.body, device=self.device)
        dev = env.device
        policy = self.policy.to(dev) if self.policy is not None else None
        gen = torch.Generator(device=dev)
        gen.manual_seed(self.config.seed)
        clips = torch.arange(n, device=dev)
        obs = env.reset_to(clips, torch.zeros(n, dtype=torch.int64, device=dev), lift=True)
        lengths = lib.clip_length
        T = int(lengths.max().item())
        q_rec = torch.zeros(T, n, env.model.nq, device=dev)
        fail_rec = torch.zeros(T, n, dtype=torch.bool, device=dev)
        err_rec = torch.zeros(T, n, device=dev)
        q_rec[0] = env.state.torch().q
        for t in range(1, T):
            if policy is None:
                action = torch.zeros(n, ACT_DIM, device=dev)
            else:
                action = policy.act(obs, deterministic=self.config.deterministic, generator=gen)
            obs, _, terminated, _, info = env.step_no_reset(action)
            live = t < lengths
            fail = terminated & live
            err_rec[t] = info["joint_error"]
            # failed envs go back onto the reference at this frame and continue
            env.reset_envs(fail, clips, torch.full((n,), t, device=dev), lift=True)
            obs = torch.where(fail[:, None], env.observation(), obs)
            q_rec[t] = env.state.torch().q
            fail_rec[t] = fail
        q_np = q_rec.cpu().numpy().astype(np.float64)
        fail_np = fail_rec.cpu().numpy()
        err_np = err_rec.cpu().numpy()
        motions_out, success, failed_frames, errors = [], [], [], []
        for i, (m_in, m_sim) in enumerate(zip(motions, sim_in)):
            L = m_sim.num_frames
            q = q_np[:L, i]
            local_dfs = np.concatenate([q[:, None, 3:7], q[:, 7:].reshape(L, 23, 4)], 1)
            sim_m = Motion(SIM_FPS, q[:, :3], local_dfs[:, skeleton.SMPL_TO_DFS], self.body.offsets, m_in.name, dict(m_in.meta))
            if abs(m_in.fps - SIM_FPS) >= 1e-9 or m_in.num_frames != L:
                sim_m = resample(sim_m, m_in.fps, m_in.num_frames)
            frames = np.flatnonzero(fail_np[:L, i])
            frames_in = sorted({min(int(round(f * m_in.fps / SIM_FPS)), m_in.num_frames - 1) for f in frames})
            sim_m.meta["physics_success"] = bool(len(frames) == 0)
            sim_m.meta["physics_failed_frames"] = frames_in
            motions_out.append(sim_m)
            success.append(len(frames) == 0)
            failed_frames.append(frames_in)
            errors.append(float(err_np[1:L, i].mean()) if L > 1 else 0.0)
        return ProjectionResult(motions_out, np.array(success, dtype=bool), failed_frames, np.array(errors))

