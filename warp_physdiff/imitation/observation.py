"""The imitation policy's observation: the humanoid in its heading frame and the next reference frames.

The *heading frame* is the root's yaw alone (rotation about world Z, :func:`quat_heading`) with
its origin at the root; every vector below is rotated into it, so the policy does not depend on
where the humanoid stands or which way it faces. Rotations are 6D (the first two columns of the
rotation matrix, :func:`warp_physdiff.motion.rotations.quat_to_6d`). Bodies are in the
simulator's depth-first order, ``J = 24``.

The same observation in one Warp launch: :func:`warp_physdiff.kernels.observation.imitation_observation_warp`
(``ImitationEnvConfig.observation_kernel``; equal to this one to float32 rounding).

Layout (``obs_dim = 358 + 432 K`` for ``K`` future reference frames; 790 for K = 1):

==============================  =========  ===================================================
block                           size       content
==============================  =========  ===================================================
root height                     1          root z [m]
body positions                  3 (J - 1)  bodies 1..J-1 relative to the root [m]
body rotations                  6 J        body orientations in the heading frame
body linear velocities          3 J        [m/s]
body angular velocities         3 J        [rad/s]
then per future frame f = 1..K:
position differences            3 J        reference minus simulated body positions [m]
reference positions             3 J        reference body positions relative to the root [m]
rotation differences            6 J        ``h^* (q_ref q_sim^*) h``, the rotation taking each
                                           simulated body to its reference
linear velocity differences     3 J        reference minus simulated [m/s]
angular velocity differences    3 J        reference minus simulated [rad/s]
==============================  =========  ===================================================
"""

from __future__ import annotations

import torch

from ..motion import rotations as rot
from .library import ReferenceFrames

__all__ = ["SELF_OBS_DIM", "FRAME_OBS_DIM", "observation_dim", "imitation_observation"]

_J = 24
SELF_OBS_DIM = 1 + 3 * (_J - 1) + 6 * _J + 3 * _J + 3 * _J
"""Size of the humanoid's own block (358)."""
FRAME_OBS_DIM = 3 * _J + 3 * _J + 6 * _J + 3 * _J + 3 * _J
"""Size of each future reference frame's block (432)."""


def observation_dim(num_future_frames: int) -> int:
    """Observation size for ``num_future_frames`` reference frames."""
    if num_future_frames < 1:
        raise ValueError(f"num_future_frames: expected at least 1, got {num_future_frames}")
    return SELF_OBS_DIM + FRAME_OBS_DIM * num_future_frames


def imitation_observation(body_pos: torch.Tensor, body_quat: torch.Tensor, body_lin_vel: torch.Tensor,
                          body_ang_vel: torch.Tensor, refs: list[ReferenceFrames]) -> torch.Tensor:
    """Observation ``[B, observation_dim(len(refs))]`` (float32) of the simulated bodies and references.

    Args:
        body_pos: world body (joint) positions ``[B, J, 3]`` [m].
        body_quat: world body orientations ``[B, J, 4]`` w-x-y-z.
        body_lin_vel: world linear velocities ``[B, J, 3]`` [m/s].
        body_ang_vel: world angular velocities ``[B, J, 3]`` [rad/s].
        refs: the next reference frames, nearest first, each with ``[B, ...]`` fields.
    """
    B, J = body_pos.shape[0], body_pos.shape[1]
    if J != _J or tuple(body_quat.shape) != (B, J, 4):
        raise ValueError(f"body_pos, body_quat: expected [B, {_J}, 3] and [B, {_J}, 4], "
                         f"got {tuple(body_pos.shape)}, {tuple(body_quat.shape)}")
    if not refs:
        raise ValueError("refs: expected at least one reference frame")
    root = body_pos[:, :1]
    h = rot.quat_heading(body_quat[:, 0])[:, None]  # [B, 1, 4]
    h_inv = rot.quat_conj(h).expand(B, J, 4)

    def to_h(v: torch.Tensor) -> torch.Tensor:
        return rot.quat_rotate(h_inv[:, : v.shape[1]], v)

    parts = [
        body_pos[:, 0, 2:3],
        to_h(body_pos[:, 1:] - root).reshape(B, -1),
        rot.quat_to_6d(rot.quat_mul(h_inv, body_quat)).reshape(B, -1),
        to_h(body_lin_vel).reshape(B, -1),
        to_h(body_ang_vel).reshape(B, -1),
    ]
    for ref in refs:
        diff_q = rot.quat_mul(rot.quat_mul(h_inv, rot.quat_mul(ref.body_quat, rot.quat_conj(body_quat))),
                              h.expand(B, J, 4))
        parts += [
            to_h(ref.body_pos - body_pos).reshape(B, -1),
            to_h(ref.body_pos - root).reshape(B, -1),
            rot.quat_to_6d(diff_q).reshape(B, -1),
            to_h(ref.body_lin_vel - body_lin_vel).reshape(B, -1),
            to_h(ref.body_ang_vel - body_ang_vel).reshape(B, -1),
        ]
    return torch.cat(parts, -1).to(torch.float32)
