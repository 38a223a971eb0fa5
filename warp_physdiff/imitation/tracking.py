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
from .library import MotionLibrary
from .training import torch_device

__all__ = ["SIM_FPS", "TrackingRollout", "track_clips"]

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
                residual: bool = True) -> TrackingRollout:
    """Track 30 fps references (each >= 2 frames) with ``policy`` (None: zero actions).

    ``residual=False`` zeroes the policy's 6 residual-wrench components.
    """
    n = len(motions)
    lib = MotionLibrary(motions, device=torch_device(device), offsets=body.offsets)
    env = ImitationEnv(lib, num_envs=n, config=env_config, body=body, device=device)
    dev = env.device
    if policy is not None:
        policy = policy.to(dev)
    gen = torch.Generator(device=dev)
    gen.manual_seed(seed)
    clips = torch.arange(n, device=dev)
    obs = env.reset_to(clips, torch.zeros(n, dtype=torch.int64, device=dev), lift=True)
    lengths = lib.clip_length
    T = int(lengths.max().item())
    q_rec = torch.zeros(T, n, env.model.nq, device=dev)
    fail_rec = torch.zeros(T, n, dtype=torch.bool, device=dev)
    err_rec = torch.zeros(T, n, device=dev)
    wrench_rec = torch.zeros(T, n, 6, device=dev)
    q_rec[0] = env.state.torch().q
    for t in range(1, T):
        if policy is None:
            action = torch.zeros(n, ACT_DIM, device=dev)
        else:
            action = policy.act(obs, deterministic=deterministic, generator=gen)
        if not residual:
            action = torch.cat([action[:, :NUM_JOINT_ACTIONS], torch.zeros_like(action[:, NUM_JOINT_ACTIONS:])], -1)
        obs, _, terminated, _, info = env.step_no_reset(action)
        err_rec[t] = info["joint_error"]
        wrench_rec[t] = env._ctrl.root_wrench  # the world wrench applied over this step
        fail = terminated & (t < lengths)
        # failed envs go back onto the reference at this frame and continue
        env.reset_envs(fail, clips, torch.full((n,), t, device=dev), lift=True)
        obs = torch.where(fail[:, None], env.observation(), obs)
        q_rec[t] = env.state.torch().q
        fail_rec[t] = fail
    q_np = q_rec.cpu().numpy().astype(np.float64)
    fail_np = fail_rec.cpu().numpy()
    err_np = err_rec.cpu().numpy()
    w_np = wrench_rec.cpu().numpy().astype(np.float64)
    out = TrackingRollout([], [], [], [])
    for i, m in enumerate(motions):
        L = m.num_frames
        q = q_np[:L, i]
        local_dfs = np.concatenate([q[:, None, 3:7], q[:, 7:].reshape(L, 23, 4)], 1)
        out.simulated.append(Motion(SIM_FPS, q[:, :3], local_dfs[:, skeleton.SMPL_TO_DFS], body.offsets,
                                    m.name, dict(m.meta)))
        out.failed_frames.append(np.flatnonzero(fail_np[:L, i]))
        out.joint_error.append(err_np[1:L, i])
        out.residual_wrench.append(w_np[:L, i])
    return out
