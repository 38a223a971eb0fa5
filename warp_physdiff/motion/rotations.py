"""Every rotation convention of the project, in one module.

Conventions
-----------
* Quaternions are **w-x-y-z** (scalar first), as in MuJoCo, everywhere in the project's arrays.
  Warp and scipy use x-y-z-w: convert only at those boundaries with :func:`wxyz_to_xyzw` and
  :func:`xyzw_to_wxyz`.
* A quaternion ``q`` acts on column vectors: ``quat_rotate(q, v) = q v q*``; ``quat_mul(a, b)``
  is the rotation ``b`` followed by ``a`` (``R(a b) = R(a) R(b)``).
* Rotation vectors (exp map, axis times angle in radians) are ``(..., 3)``.
* 6D rotations (Zhou et al. 2019) are the first two **columns** of the rotation matrix,
  concatenated: ``(..., 6) = [R[:, 0], R[:, 1]]``.  (HumanML3D's cont6d is also the first two
  columns, of a matrix in its Y-up frame; :mod:`warp_physdiff.motion.humanml3d` converts the
  frame at its boundary.)

All functions accept numpy arrays or torch tensors of any leading shape and return the same
kind, computing in the input's dtype.
"""

from __future__ import annotations

import numpy as np

try:  # torch is a dependency, but keep this module importable for numpy-only use
    import torch
except ImportError:  # pragma: no cover
    torch = None

__all__ = [
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
    "quat_identity",
    "quat_normalize",
    "quat_conj",
    "quat_mul",
    "quat_rotate",
    "quat_rotate_inv",
    "quat_from_rotvec",
    "quat_to_rotvec",
    "quat_angle",
    "quat_to_matrix",
    "matrix_to_quat",
    "matrix_to_6d",
    "sixd_to_matrix",
    "quat_to_6d",
    "sixd_to_quat",
    "quat_slerp",
    "quat_canonical",
    "quat_continuous",
    "quat_from_axis_angle",
    "quat_yaw",
    "quat_heading",
]


def _is_torch(x) -> bool:
    return torch is not None and isinstance(x, torch.Tensor)


def _stack(xs, x):
    return torch.stack(xs, -1) if _is_torch(x) else np.stack(xs, -1)


def _xp(x):
    return torch if _is_torch(x) else np


def wxyz_to_xyzw(q):
    """(..., 4) w-x-y-z -> x-y-z-w (Warp, scipy)."""
    return q[..., [1, 2, 3, 0]]


def xyzw_to_wxyz(q):
    """(..., 4) x-y-z-w (Warp, scipy) -> w-x-y-z."""
    return q[..., [3, 0, 1, 2]]


def quat_identity(shape=(), dtype=np.float64):
    """Identity quaternions of shape ``shape + (4,)`` (numpy)."""
    q = np.zeros(tuple(shape) + (4,), dtype=dtype)
    q[..., 0] = 1.0
    return q


def quat_normalize(q, eps: float = 1e-12):
    """Unit quaternions (..., 4)."""
    n = ((q * q).sum(-1, keepdims=True)) ** 0.5
    if _is_torch(q):
        return q / n.clamp_min(eps)
    return q / np.maximum(n, eps)


def quat_conj(q):
    """Conjugate (= inverse of a unit quaternion), (..., 4)."""
    s = q[..., :1]
    return _cat([s, -q[..., 1:]], q)


def _cat(xs, x):
    return torch.cat(xs, -1) if _is_torch(x) else np.concatenate(xs, -1)


def quat_mul(a, b):
    """Hamilton product ``a b`` of (..., 4) quaternions (broadcasting)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return _stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        aw,
    )


def _cross(a, b):
    return _stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        a[..., 0],
    )


def quat_rotate(q, v):
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4): ``q v q*``."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quat_rotate_inv(q, v):
    """Rotate vectors by the inverse of unit quaternions ``q``: ``q* v q``."""
    return quat_rotate(quat_conj(q), v)


def quat_from_rotvec(r, eps: float = 1e-8):
    """Exp map: rotation vectors (..., 3) [rad] -> unit quaternions (..., 4)."""
    xp = _xp(r)
    angle = ((r * r).sum(-1, keepdims=True)) ** 0.5
    half = 0.5 * angle
    small = angle < eps
    safe = xp.where(small, xp.ones_like(angle), angle)
    # sin(angle / 2) / angle, with its Taylor series near 0
    k = xp.where(small, 0.5 - angle * angle / 48.0, xp.sin(half) / safe)
    return _cat([xp.cos(half), r * k], r)


def quat_to_rotvec(q, eps: float = 1e-8):
    """Log map: unit quaternions (..., 4) -> rotation vectors (..., 3), angle in [0, pi]."""
    q = quat_canonical(q)
    w = q[..., :1]
    v = q[..., 1:]
    s = ((v * v).sum(-1, keepdims=True)) ** 0.5
    if _is_torch(q):
        angle = 2.0 * torch.atan2(s, w)
        k = torch.where(s < eps, 2.0 / w.clamp_min(1e-12), angle / torch.where(s < eps, torch.ones_like(s), s))
    else:
        angle = 2.0 * np.arctan2(s, w)
        k = np.where(s < eps, 2.0 / np.maximum(w, 1e-12), angle / np.where(s < eps, 1.0, s))
    return v * k


def quat_angle(q):
    """Rotation angle in [0, pi] of unit quaternions (..., 4) -> (...)."""
    s = ((q[..., 1:] * q[..., 1:]).sum(-1)) ** 0.5
    w = q[..., 0]
    if _is_torch(q):
        return 2.0 * torch.atan2(s, w.abs())
    return 2.0 * np.arctan2(s, np.abs(w))


def quat_to_matrix(q):
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        _stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], w),
        _stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], w),
        _stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], w),
    ]
    return torch.stack(rows, -2) if _is_torch(q) else np.stack(rows, -2)


def matrix_to_quat(m):
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) with w >= 0.

    Uses the numerically stable branch on the largest of (w, x, y, z) (Shepperd's method).
    """
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    cands = [
        _stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], m00),
        _stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], m00),
        _stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], m00),
        _stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], m00),
    ]
    diag = _stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], m00)
    if _is_torch(m):
        c = torch.stack(cands, -2)  # (..., 4, 4)
        best = diag.argmax(-1)
        q = torch.gather(c, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    else:
        c = np.stack(cands, -2)
        best = diag.argmax(-1)
        q = np.take_along_axis(c, best[..., None, None], -2)[..., 0, :]
    q = quat_normalize(q)
    return quat_canonical(q)


def quat_canonical(q):
    """The representative of ``q`` / ``-q`` with w >= 0, (..., 4)."""
    if _is_torch(q):
        return torch.where(q[..., :1] < 0, -q, q)
    return np.where(q[..., :1] < 0, -q, q)


def quat_continuous(q, axis: int = 0):
    """Flip signs along ``axis`` (time) so that consecutive quaternions have a positive dot product.

    ``q``: numpy array (T, ..., 4); returns a new array.
    """
    q = np.moveaxis(np.array(q, copy=True), axis, 0)
    if q.shape[0] < 2:
        return np.moveaxis(q, 0, axis)
    # The frame-by-frame rule (flip q[t] when its dot with the already flipped q[t-1] is < 0) in
    # one pass: negation is exact, so the flipped dot is the original one times q[t-1]'s sign;
    # q[t]'s sign is thus the product of the signs of the original dots since the last frame
    # whose dot was 0 or NaN (where the rule keeps q[t] as it is, whatever came before).
    d = (q[1:] * q[:-1]).sum(-1, keepdims=True)
    T = q.shape[0]
    neg = np.concatenate([np.zeros_like(d[:1], dtype=np.int64), np.cumsum(d < 0, axis=0, dtype=np.int64)], 0)
    t = np.arange(T).reshape((T,) + (1,) * (q.ndim - 1))
    reset = np.concatenate([np.ones_like(d[:1], dtype=bool), ~((d < 0) | (d > 0))], 0)
    last = np.maximum.accumulate(np.where(reset, t, 0), axis=0)
    flips = neg - np.take_along_axis(neg, last, axis=0)
    q = np.where(flips % 2 == 1, -q, q)
    return np.moveaxis(q, 0, axis)


def matrix_to_6d(m):
    """Rotation matrices (..., 3, 3) -> 6D (..., 6): the first two columns."""
    return _cat([m[..., :, 0], m[..., :, 1]], m)


def sixd_to_matrix(d6, eps: float = 1e-8):
    """6D (..., 6) -> rotation matrices (..., 3, 3) by Gram-Schmidt (columns a, b, a x b)."""
    a1 = d6[..., 0:3]
    a2 = d6[..., 3:6]
    if _is_torch(d6):
        b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(eps)
        b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
        b2 = b2 / b2.norm(dim=-1, keepdim=True).clamp_min(eps)
        b3 = torch.cross(b1, b2, dim=-1)
        return torch.stack([b1, b2, b3], -1)
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), eps)
    b2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    b2 = b2 / np.maximum(np.linalg.norm(b2, axis=-1, keepdims=True), eps)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], -1)


def quat_to_6d(q):
    """Unit quaternions (..., 4) -> 6D (..., 6)."""
    return matrix_to_6d(quat_to_matrix(q))


def sixd_to_quat(d6):
    """6D (..., 6) -> unit quaternions (..., 4), w >= 0."""
    return matrix_to_quat(sixd_to_matrix(d6))


def _like(x, ref):
    """``x`` (a tensor, a number or an array) as a tensor of ``ref``'s dtype and device; a number
    becomes a device-side fill, not a host-to-device copy."""
    if isinstance(x, torch.Tensor):
        return x.to(dtype=ref.dtype, device=ref.device)
    if isinstance(x, (int, float)):
        return ref.new_full((), float(x))
    return torch.as_tensor(x, dtype=ref.dtype, device=ref.device)


def quat_slerp(q0, q1, t):
    """Spherical linear interpolation between unit quaternions (..., 4) at fractions ``t``.

    ``t`` is a scalar or an array broadcastable to ``q0.shape[:-1]``. Takes the shorter arc and
    falls back to normalised linear interpolation for nearly equal inputs.
    """
    xp = _xp(q0)
    if _is_torch(q0):
        t = _like(t, q0)[..., None]
    else:
        t = np.asarray(t, dtype=q0.dtype)[..., None]
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = xp.where(dot < 0, -q1, q1)
    dot = xp.clip(xp.abs(dot), 0.0, 1.0)
    theta = xp.arccos(dot) if not _is_torch(q0) else torch.acos(dot)
    sin_theta = xp.sin(theta)
    near = sin_theta < 1e-6
    safe = xp.where(near, xp.ones_like(sin_theta), sin_theta)
    w0 = xp.where(near, 1.0 - t, xp.sin((1.0 - t) * theta) / safe)
    w1 = xp.where(near, t, xp.sin(t * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_from_axis_angle(axis, angle):
    """Quaternions (..., 4) for rotations of ``angle`` [rad] (scalar or (...)) about unit ``axis`` (..., 3)."""
    xp = _xp(axis)
    if _is_torch(axis):
        angle = _like(angle, axis)[..., None]
    else:
        angle = np.asarray(angle, dtype=np.result_type(axis, np.float32))[..., None]
    half = 0.5 * angle
    c = xp.cos(half) + 0 * axis[..., :1]
    return _cat([c, axis * xp.sin(half)], axis)


def quat_yaw(q):
    """Heading angle [rad] about the world Z (up) axis of orientations (..., 4) -> (...).

    The heading is the direction of the body's X (forward) axis projected onto the ground.
    """
    x_axis = _xp(q).zeros_like(q[..., 1:])
    x_axis[..., 0] = 1.0  # made on q's device: no host-to-device copy (a CUDA graph capture refuses one)
    fwd = quat_rotate(q, x_axis)
    return torch.atan2(fwd[..., 1], fwd[..., 0]) if _is_torch(q) else np.arctan2(fwd[..., 1], fwd[..., 0])


def quat_heading(q):
    """Pure rotations about world Z with the heading of ``q`` (..., 4) -> (..., 4)."""
    yaw = quat_yaw(q)
    xp = _xp(q)
    z = xp.zeros_like(yaw)
    return _stack([xp.cos(0.5 * yaw), z, z, xp.sin(0.5 * yaw)], yaw)
