"""The imitation policy's observation in one Warp launch (``ImitationEnvConfig.observation_kernel``).

Computes what :func:`warp_physdiff.imitation.observation.imitation_observation` computes with
716 torch (aten) operators for K = 1, in one kernel with one thread per (env, body): the same layout (see that
module's docstring), the same heading frame (the root's yaw ``atan2(f_y, f_x)`` of its forward
axis ``f = R_root e_x``, about world Z, origin at the root), the same 6D rotations (first two
columns of the rotation matrix), equal to it to float32 rounding.

Frames and units: every input is in the world frame (Z up), positions [m], linear velocities
[m/s], angular velocities [rad/s], orientations w-x-y-z in the arrays (Warp's x-y-z-w only inside
the kernel). Bodies are in the simulator's depth-first order, ``J = 24``.

The kernel is not differentiable through torch (its output has no autograd history); the
observation is an input of the policy, never differentiated.
"""

from __future__ import annotations

import torch
import warp as wp

from .spatial import quat_from_wxyz

__all__ = ["NUM_BODIES", "imitation_observation_warp"]

NUM_BODIES = 24
"""Bodies ``J`` of the observed humanoid."""
_J = NUM_BODIES
_SELF = wp.constant(1 + 3 * (_J - 1) + 6 * _J + 3 * _J + 3 * _J)  # 358
_FRAME = wp.constant(3 * _J + 3 * _J + 6 * _J + 3 * _J + 3 * _J)  # 432
# offsets of the humanoid's own blocks in an observation row
_O_POS = wp.constant(1)
_O_ROT = wp.constant(1 + 3 * (_J - 1))
_O_LIN = wp.constant(1 + 3 * (_J - 1) + 6 * _J)
_O_ANG = wp.constant(1 + 3 * (_J - 1) + 9 * _J)
# offsets inside each future frame's block
_F_DPOS = wp.constant(0)
_F_RPOS = wp.constant(3 * _J)
_F_DROT = wp.constant(6 * _J)
_F_DLIN = wp.constant(12 * _J)
_F_DANG = wp.constant(15 * _J)


@wp.func
def _load_vec3(a: wp.array3d(dtype=float), env: int, b: int):
    """Row ``(env, b)`` of an ``(N, J, 3)`` array as a vec3."""
    return wp.vec3(a[env, b, 0], a[env, b, 1], a[env, b, 2])


@wp.func
def _load_quat(a: wp.array3d(dtype=float), env: int, b: int):
    """Row ``(env, b)`` of an ``(N, J, 4)`` w-x-y-z array as a Warp quaternion (not normalised)."""
    return quat_from_wxyz(a[env, b, 0], a[env, b, 1], a[env, b, 2], a[env, b, 3])


@wp.func
def _load_ref_vec3(a: wp.array4d(dtype=float), f: int, env: int, b: int):
    """Row ``(f, env, b)`` of a ``(K, N, J, 3)`` array as a vec3."""
    return wp.vec3(a[f, env, b, 0], a[f, env, b, 1], a[f, env, b, 2])


@wp.func
def _load_ref_quat(a: wp.array4d(dtype=float), f: int, env: int, b: int):
    """Row ``(f, env, b)`` of a ``(K, N, J, 4)`` w-x-y-z array as a Warp quaternion."""
    return quat_from_wxyz(a[f, env, b, 0], a[f, env, b, 1], a[f, env, b, 2], a[f, env, b, 3])


@wp.func
def _to_heading(c: float, s: float, v: wp.vec3):
    """World vector ``v`` in the heading frame of yaw ``(cos, sin) = (c, s)`` (rotation by ``-yaw`` about Z)."""
    return wp.vec3(c * v[0] + s * v[1], c * v[1] - s * v[0], v[2])


@wp.func
def _write_vec3(out: wp.array2d(dtype=float), env: int, k: int, v: wp.vec3):
    """``v`` at ``out[env, k:k + 3]``."""
    out[env, k] = v[0]
    out[env, k + 1] = v[1]
    out[env, k + 2] = v[2]


@wp.func
def _write_6d(out: wp.array2d(dtype=float), env: int, k: int, col0: wp.vec3, col1: wp.vec3):
    """The 6D rotation ``[col0, col1]`` (first two matrix columns) at ``out[env, k:k + 6]``."""
    _write_vec3(out, env, k, col0)
    _write_vec3(out, env, k + 3, col1)


@wp.kernel
def _imitation_observation(
    # Simulated bodies in (N, J, .):
    body_pos_in: wp.array3d(dtype=float),
    body_quat_in: wp.array3d(dtype=float),
    body_lin_vel_in: wp.array3d(dtype=float),
    body_ang_vel_in: wp.array3d(dtype=float),
    # Reference frames in (K, N, J, .):
    ref_pos_in: wp.array4d(dtype=float),
    ref_quat_in: wp.array4d(dtype=float),
    ref_lin_vel_in: wp.array4d(dtype=float),
    ref_ang_vel_in: wp.array4d(dtype=float),
    num_frames: int,
    # Out (N, 358 + 432 K):
    obs_out: wp.array2d(dtype=float),
):
    env, b = wp.tid()
    # heading frame of the root: yaw of its forward (X) axis, as rotations.quat_heading
    q_root = _load_quat(body_quat_in, env, 0)
    fwd = wp.quat_rotate(q_root, wp.vec3(1.0, 0.0, 0.0))
    yaw = wp.atan2(fwd[1], fwd[0])
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    root = _load_vec3(body_pos_in, env, 0)
    pos = _load_vec3(body_pos_in, env, b)
    q = _load_quat(body_quat_in, env, b)
    lin = _load_vec3(body_lin_vel_in, env, b)
    ang = _load_vec3(body_ang_vel_in, env, b)
    ex = wp.vec3(1.0, 0.0, 0.0)
    ey = wp.vec3(0.0, 1.0, 0.0)
    if b == 0:
        obs_out[env, 0] = root[2]
    else:
        _write_vec3(obs_out, env, _O_POS + 3 * (b - 1), _to_heading(c, s, pos - root))
    # the body's orientation in the heading frame: first two columns of R_h^T R_b
    _write_6d(obs_out, env, _O_ROT + 6 * b, _to_heading(c, s, wp.quat_rotate(q, ex)),
              _to_heading(c, s, wp.quat_rotate(q, ey)))
    _write_vec3(obs_out, env, _O_LIN + 3 * b, _to_heading(c, s, lin))
    _write_vec3(obs_out, env, _O_ANG + 3 * b, _to_heading(c, s, ang))
    # the heading frame's X and Y axes in the world, for R_h^T M R_h below
    hx = wp.vec3(c, s, 0.0)
    hy = wp.vec3(-s, c, 0.0)
    q_conj = wp.quat_inverse(q)
    for f in range(num_frames):
        base = _SELF + _FRAME * f
        r_pos = _load_ref_vec3(ref_pos_in, f, env, b)
        r_q = _load_ref_quat(ref_quat_in, f, env, b)
        _write_vec3(obs_out, env, base + _F_DPOS + 3 * b, _to_heading(c, s, r_pos - pos))
        _write_vec3(obs_out, env, base + _F_RPOS + 3 * b, _to_heading(c, s, r_pos - root))
        # h^* (q_ref q_sim^*) h: its matrix's columns are R_h^T M R_h e_x and R_h^T M R_h e_y
        d = r_q * q_conj
        _write_6d(obs_out, env, base + _F_DROT + 6 * b, _to_heading(c, s, wp.quat_rotate(d, hx)),
                  _to_heading(c, s, wp.quat_rotate(d, hy)))
        d_lin = _load_ref_vec3(ref_lin_vel_in, f, env, b) - lin
        d_ang = _load_ref_vec3(ref_ang_vel_in, f, env, b) - ang
        _write_vec3(obs_out, env, base + _F_DLIN + 3 * b, _to_heading(c, s, d_lin))
        _write_vec3(obs_out, env, base + _F_DANG + 3 * b, _to_heading(c, s, d_ang))


def _check(name: str, t, shape: tuple, device) -> None:
    """``t`` must be a float32 torch tensor of ``shape`` on ``device``."""
    if not isinstance(t, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    if t.dtype != torch.float32:
        raise ValueError(f"{name}: expected dtype torch.float32, got {t.dtype}")
    if tuple(t.shape) != shape:
        raise ValueError(f"{name}: expected shape {list(shape)}, got {list(t.shape)}")
    if t.device != device:
        raise ValueError(f"{name}: expected a tensor on {device}, got one on {t.device}")


def _stack_refs(refs, name: str, B: int, C: int, device) -> torch.Tensor:
    """Field ``name`` of every reference frame as one ``(K, B, J, C)`` tensor (K = 1: a view, no copy)."""
    ts = []
    for i, r in enumerate(refs):
        t = getattr(r, name, None)
        _check(f"refs[{i}].{name}", t, (B, _J, C), device)
        ts.append(t)
    return ts[0].unsqueeze(0) if len(ts) == 1 else torch.stack(ts)


def imitation_observation_warp(body_pos: torch.Tensor, body_quat: torch.Tensor, body_lin_vel: torch.Tensor,
                               body_ang_vel: torch.Tensor, refs, out: torch.Tensor | None = None) -> torch.Tensor:
    """Observation ``[B, 358 + 432 K]`` (float32) of the simulated bodies and ``K = len(refs)``
    reference frames, in one Warp launch on the tensors' device (see the module docstring).

    Args:
        body_pos: world body (joint) positions ``[B, J, 3]`` [m], float32.
        body_quat: world body orientations ``[B, J, 4]`` w-x-y-z unit quaternions, float32.
        body_lin_vel: world linear velocities ``[B, J, 3]`` [m/s], float32.
        body_ang_vel: world angular velocities ``[B, J, 3]`` [rad/s], float32.
        refs: the next reference frames, nearest first: objects with ``body_pos``, ``body_quat``,
            ``body_lin_vel`` and ``body_ang_vel`` of the same shapes
            (:class:`~warp_physdiff.imitation.library.ReferenceFrames`). With ``K > 1`` each field
            is stacked (one copy each) before the launch.
        out: where to write, a contiguous float32 ``[B, 358 + 432 K]`` tensor on the same device
            (default: a new one); it is overwritten and returned.
    """
    if not isinstance(body_pos, torch.Tensor) or body_pos.dim() != 3:
        raise ValueError(f"body_pos: expected a float32 tensor [B, {_J}, 3], got "
                         f"{tuple(body_pos.shape) if isinstance(body_pos, torch.Tensor) else type(body_pos).__name__}")
    B, dev = body_pos.shape[0], body_pos.device
    _check("body_pos", body_pos, (B, _J, 3), dev)
    _check("body_quat", body_quat, (B, _J, 4), dev)
    _check("body_lin_vel", body_lin_vel, (B, _J, 3), dev)
    _check("body_ang_vel", body_ang_vel, (B, _J, 3), dev)
    if not isinstance(refs, (list, tuple)) or not refs:
        raise ValueError("refs: expected a non-empty list of reference frames")
    K = len(refs)
    ref_pos = _stack_refs(refs, "body_pos", B, 3, dev)
    ref_quat = _stack_refs(refs, "body_quat", B, 4, dev)
    ref_lin = _stack_refs(refs, "body_lin_vel", B, 3, dev)
    ref_ang = _stack_refs(refs, "body_ang_vel", B, 3, dev)
    dim = _SELF + _FRAME * K
    if out is None:
        out = torch.empty((B, dim), dtype=torch.float32, device=dev)
    else:
        _check("out", out, (B, dim), dev)
        if not out.is_contiguous():
            raise ValueError("out: expected a contiguous tensor")
    if B == 0:
        return out
    wp.init()  # no-op once Warp is initialised

    def w(t: torch.Tensor) -> wp.array:
        return wp.from_torch(t, dtype=wp.float32, requires_grad=False)

    wp.launch(
        _imitation_observation,
        dim=(B, _J),
        inputs=[w(body_pos), w(body_quat), w(body_lin_vel), w(body_ang_vel), w(ref_pos), w(ref_quat), w(ref_lin),
                w(ref_ang), K],
        outputs=[w(out)],
        device=wp.device_from_torch(dev),
    )
    return out
