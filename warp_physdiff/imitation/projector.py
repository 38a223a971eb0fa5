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

On CUDA each control step (observation, policy mean, env step, failure check and reset,
recording) is one CUDA graph replay (``ProjectorConfig.cuda_graph``, on by default; ``False`` for the eager loop;
:class:`~warp_physdiff.imitation.tracking.TrackingLoop`, ``docs/projection_graph.md``); the loop
makes no host sync until the end of each batch. The last batch's loop (env, simulator model,
buffers, graphs; graphed or eager) is kept and restarted on the next batch of the same motion
lengths, so PhysDiff's repeated projections of one batch build their env and capture their
graphs once.

Without a policy (``policy=None``) the projector tracks with zero actions: PD targets on the
reference, no residual wrench -- a baseline for tests and comparisons, not PhysDiff's projection.
"""

from __future__ import annotations

import dataclasses

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..body.spec import BodySpec, default_body
from ..motion.motion import Motion
from ..motion.ops import resample, resample_batch
from ..policy import ActorCritic
from .env import ACT_DIM, ImitationEnvConfig
from .export import SHIPPED_POLICY, load_policy
from .tracking import SIM_FPS, TrackingLoop
from .training import torch_device

__all__ = ["ProjectorConfig", "ProjectionResult", "PhysicsProjector"]

@dataclass(frozen=True)
class ProjectorConfig:
    """Settings of :class:`PhysicsProjector`."""

    batch_size: int = 1024
    """motions simulated in parallel (one env each); more are done in batches"""
    deterministic: bool = True
    """act with the policy's mean (True) or sample from it"""
    seed: int = 0
    """seed of the action noise when not deterministic"""
    residual: bool = True
    """apply the policy's residual root wrench (False zeroes it: a diagnostic, not PhysDiff's projection)"""
    cuda_graph: bool = True
    """on CUDA, replay each control step as one CUDA graph (deterministic or zero actions; see
    docs/projection_graph.md); ignored on CPU. Checked against the eager loop on an H200
    (``benchmarks/projection_graph_check.py``): bitwise equal at 1 and 8 motions, 8-10x faster
    at one motion"""
    observation_kernel: bool = True
    """compute the policy's observations in one Warp launch (``ImitationEnvConfig.observation_kernel``,
    equal to the torch operators within float32 rounding) whatever the policy's env settings say;
    False keeps the env settings' choice"""
    wrench_down_force_limit: float | None = None
    """bound of the downward (world -Z) residual root force during projection [N]; None: the
    policy's trained bound (``ImitationEnvConfig.wrench_down_force_limit``). 0 takes away the
    force with which the foot-slip and foot-skate fine-tunes press the standing body onto the
    ground (``benchmarks/residual_wrench_use.py``); the upward and horizontal bounds are kept"""

    def __post_init__(self) -> None:
        for name in ("cuda_graph", "observation_kernel"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"ProjectorConfig.{name}: expected a bool, got {getattr(self, name)!r}")
        d = self.wrench_down_force_limit
        if d is not None and not (isinstance(d, (int, float)) and not isinstance(d, bool) and d >= 0):
            raise ValueError(f"ProjectorConfig.wrench_down_force_limit: expected None or a non-negative force [N], got {d!r}")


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
        if config.observation_kernel and not self.env_config.observation_kernel:
            self.env_config = dataclasses.replace(self.env_config, observation_kernel=True)
        if config.wrench_down_force_limit is not None:
            self.env_config = dataclasses.replace(self.env_config, wrench_down_force_limit=float(config.wrench_down_force_limit))
        self.policy = policy
        self._loop: TrackingLoop | None = None
        """the last graphed batch's tracking loop (CUDA), restarted on batches of the same lengths"""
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

    def _rollout(self, sim_in: list[Motion]):
        """The tracking rollout of 30 fps motions. The last batch's loop (env, simulator model,
        buffers, and when graphed the captured graphs) is kept and restarted on a batch of the
        same lengths: a restart puts every env back on its clip's first frame and reseeds the
        action noise, so it gives what a new loop would (``tests/test_projection_host.py``)."""
        cfg = self.config
        loop = self._loop
        if loop is not None and loop.lengths_match(sim_in):
            loop.restart(sim_in)
            return loop.run()
        self._loop = None  # free the last batch's env before making the new one
        graphed = cfg.cuda_graph and torch_device(self.device).type == "cuda"
        loop = TrackingLoop(sim_in, self.policy, self.env_config, self.body, self.device, cfg.deterministic,
                            cfg.seed, cfg.residual, cuda_graph=graphed)
        self._loop = loop
        return loop.run()

    @torch.no_grad()
    def _project_batch(self, motions: list[Motion]) -> ProjectionResult:
        # to 30 fps (the motions of one length and rate resampled together, as resample() does
        # motion by motion)
        sim_in = list(motions)
        todo = [k for k, m in enumerate(motions) if abs(m.fps - SIM_FPS) >= 1e-9]
        for k, m in zip(todo, resample_batch([motions[k] for k in todo], SIM_FPS)):
            sim_in[k] = m
        # a 1-frame motion is simulated for one step (the library needs 2 frames)
        sim_in = [m if m.num_frames >= 2 else resample(m, SIM_FPS, 2) for m in sim_in]
        roll = self._rollout(sim_in)
        sim_out = list(roll.simulated)
        back = [k for k, (m_in, sim_m) in enumerate(zip(motions, sim_out))
                if abs(m_in.fps - SIM_FPS) >= 1e-9 or m_in.num_frames != sim_m.num_frames]
        for k, m in zip(back, resample_batch([sim_out[k] for k in back], [motions[k].fps for k in back],
                                             [motions[k].num_frames for k in back])):
            sim_out[k] = m
        motions_out, success, failed_frames, errors = [], [], [], []
        for m_in, sim_m, frames, err in zip(motions, sim_out, roll.failed_frames, roll.joint_error):
            frames_in = sorted({min(int(round(f * m_in.fps / SIM_FPS)), m_in.num_frames - 1) for f in frames})
            sim_m.meta["physics_success"] = bool(len(frames) == 0)
            sim_m.meta["physics_failed_frames"] = frames_in
            motions_out.append(sim_m)
            success.append(len(frames) == 0)
            failed_frames.append(frames_in)
            errors.append(float(err.mean()) if len(err) else 0.0)
        return ProjectionResult(motions_out, np.array(success, dtype=bool), failed_frames, np.array(errors))

