"""Conversions between poses in SMPL order and the simulator's generalized coordinates.

``q`` / ``qd`` are the simulator's (MuJoCo's) layout in depth-first body order (see
:mod:`warp_physdiff.sim.types`); poses are the :class:`~warp_physdiff.motion.motion.Motion`
convention in SMPL order: ``root_pos`` (..., 3) [m] and ``joint_quat`` (..., 24, 4) w-x-y-z with
row 0 the root's world orientation and row j body j's rotation relative to its parent. Every
function takes numpy arrays or torch tensors and returns the same kind.
"""

from __future__ import annotations

import numpy as np

from ..body import skeleton
from ..motion import rotations as rot

__all__ = ["q_from_pose", "pose_from_q", "qd_from_q_pair"]


_INDEX_CACHE: dict = {}
"""Index tensors per (indices, device): made once, so later calls copy nothing to the device."""


def _take(x, idx, axis):
    if rot._is_torch(x):
        import torch

        key = (tuple(int(i) for i in idx), str(x.device))
        t = _INDEX_CACHE.get(key)
        if t is None:
            t = _INDEX_CACHE[key] = torch.as_tensor(np.asarray(idx, dtype=np.int64), device=x.device)
        return x.index_select(axis % x.ndim, t)
    return np.take(x, idx, axis=axis)


def _check_last(name: str, x, shape: tuple) -> None:
    got = tuple(x.shape)
    if got[len(got) - len(shape):] != shape:
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, shape))}), got {got}")


def q_from_pose(root_pos, joint_quat):
    """``q`` (..., 99) from ``root_pos`` (..., 3) and SMPL-order ``joint_quat`` (..., 24, 4)."""
    _check_last("root_pos", root_pos, (3,))
    _check_last("joint_quat", joint_quat, (24, 4))
    quat = rot.quat_normalize(_take(joint_quat, skeleton.DFS_TO_SMPL, -2))
    flat = quat.reshape(*quat.shape[:-2], 96)
    return rot._cat([root_pos, flat], root_pos)


def pose_from_q(q):
    """``(root_pos (..., 3), joint_quat (..., 24, 4))`` in SMPL order from ``q`` (..., 99)."""
    _check_last("q", q, (99,))
    quat = q[..., 3:].reshape(*q.shape[:-1], 24, 4)
    return q[..., :3], _take(quat, skeleton.SMPL_TO_DFS, -2)


def qd_from_q_pair(q0, q1, dt: float):
    """Finite-difference ``qd`` (..., 75) that takes ``q0`` to ``q1`` (..., 99) in ``dt`` [s]
    (MuJoCo's ``mj_differentiatePos``): root linear velocity (world), root and joint angular
    velocities ``log(q0^-1 q1) / dt`` in the body (child) frame."""
    _check_last("q0", q0, (99,))
    _check_last("q1", q1, (99,))
    if not dt > 0:
        raise ValueError(f"dt: expected a positive time step [s], got {dt!r}")
    lead = q0.shape[:-1]
    a = q0[..., 3:].reshape(*lead, 24, 4)
    b = q1[..., 3:].reshape(*lead, 24, 4)
    w = rot.quat_to_rotvec(rot.quat_mul(rot.quat_conj(a), b)) / dt
    return rot._cat([(q1[..., :3] - q0[..., :3]) / dt, w.reshape(*lead, 72)], q0)
