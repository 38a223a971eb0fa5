"""Semi-implicit Euler on the generalized coordinates, and the per-env finiteness flag.

``qd_out = qd + dt qdd``; the root position moves with the new world linear velocity; every
quaternion (root and ball joints) is right-multiplied by ``exp(dt w_out)`` with ``w_out`` in its
own (child / body) frame, as MuJoCo's ``mj_integratePos`` does, and renormalized.
"""

from __future__ import annotations

import warp as wp

from .kinematics import load_joint_quat
from .spatial import quat_exp


@wp.kernel
def _integrate(
    # Model:
    num_bodies: int,
    dt: float,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    qdd_in: wp.array2d(dtype=float),
    nonfinite_in: wp.array(dtype=wp.int32),
    # State out:
    q_out: wp.array2d(dtype=float),
    qd_out: wp.array2d(dtype=float),
    nonfinite_out: wp.array(dtype=wp.int32),
):
    env = wp.tid()
    nv = qd_in.shape[1]
    bad = int(0)
    for i in range(nv):
        v = qd_in[env, i] + dt * qdd_in[env, i]
        qd_out[env, i] = v
        if not wp.isfinite(v):
            bad = 1
    for i in range(3):
        x = q_in[env, i] + dt * qd_out[env, i]
        q_out[env, i] = x
        if not wp.isfinite(x):
            bad = 1
    for b in range(num_bodies):
        k = 3
        j = 3
        if b > 0:
            k = 7 + 4 * (b - 1)
            j = 6 + 3 * (b - 1)
        w = wp.vec3(qd_out[env, j], qd_out[env, j + 1], qd_out[env, j + 2])
        qn = wp.normalize(load_joint_quat(q_in, env, b) * quat_exp(w * dt))
        q_out[env, k] = qn[3]
        q_out[env, k + 1] = qn[0]
        q_out[env, k + 2] = qn[1]
        q_out[env, k + 3] = qn[2]
        if not (wp.isfinite(qn[0]) and wp.isfinite(qn[1]) and wp.isfinite(qn[2]) and wp.isfinite(qn[3])):
            bad = 1
    flag = nonfinite_in[env]
    if bad != 0:
        flag = 1
    nonfinite_out[env] = flag


def integrate(model, dt, q, qd, qdd, nonfinite_in, q_out, qd_out, nonfinite_out):
    """One semi-implicit Euler step of ``dt`` [s]; ``nonfinite_out[env]`` is 1 once any
    coordinate of the env is NaN or infinite (sticky until the env is reset)."""
    wp.launch(
        _integrate,
        dim=q.shape[0],
        inputs=[model.num_bodies, float(dt), q, qd, qdd, nonfinite_in],
        outputs=[q_out, qd_out, nonfinite_out],
        device=q.device,
    )


# -- tape-safe integration: no loops over data-sized ranges ---------------------------------
# The differentiable path (``Simulator(model, requires_grad=True)``) integrates the root and the
# ball joints in separate threads; the finiteness flag is a separate launch kept off the tape
# (integers carry no gradient).


@wp.kernel
def _integrate_root(
    dt: float,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    qdd_in: wp.array2d(dtype=float),
    # State out:
    q_out: wp.array2d(dtype=float),
    qd_out: wp.array2d(dtype=float),
):
    env = wp.tid()
    v = wp.vec3(qd_in[env, 0], qd_in[env, 1], qd_in[env, 2]) + dt * wp.vec3(qdd_in[env, 0], qdd_in[env, 1], qdd_in[env, 2])
    w = wp.vec3(qd_in[env, 3], qd_in[env, 4], qd_in[env, 5]) + dt * wp.vec3(qdd_in[env, 3], qdd_in[env, 4], qdd_in[env, 5])
    x = wp.vec3(q_in[env, 0], q_in[env, 1], q_in[env, 2]) + dt * v
    qn = wp.normalize(load_joint_quat(q_in, env, 0) * quat_exp(w * dt))
    for i in range(3):
        qd_out[env, i] = v[i]
        qd_out[env, 3 + i] = w[i]
        q_out[env, i] = x[i]
    q_out[env, 3] = qn[3]
    q_out[env, 4] = qn[0]
    q_out[env, 5] = qn[1]
    q_out[env, 6] = qn[2]


@wp.kernel
def _integrate_joints(
    dt: float,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    qdd_in: wp.array2d(dtype=float),
    # State out:
    q_out: wp.array2d(dtype=float),
    qd_out: wp.array2d(dtype=float),
):
    env, t = wp.tid()
    b = t + 1
    j = 6 + 3 * t
    k = 7 + 4 * t
    w = wp.vec3(qd_in[env, j], qd_in[env, j + 1], qd_in[env, j + 2]) + dt * wp.vec3(
        qdd_in[env, j], qdd_in[env, j + 1], qdd_in[env, j + 2])
    qn = wp.normalize(load_joint_quat(q_in, env, b) * quat_exp(w * dt))
    for i in range(3):
        qd_out[env, j + i] = w[i]
    q_out[env, k] = qn[3]
    q_out[env, k + 1] = qn[0]
    q_out[env, k + 2] = qn[1]
    q_out[env, k + 3] = qn[2]


@wp.kernel
def _finite_flag(
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    nonfinite_in: wp.array(dtype=wp.int32),
    nonfinite_out: wp.array(dtype=wp.int32),
):
    env = wp.tid()
    flag = nonfinite_in[env]
    for i in range(q_in.shape[1]):
        if not wp.isfinite(q_in[env, i]):
            flag = 1
    for i in range(qd_in.shape[1]):
        if not wp.isfinite(qd_in[env, i]):
            flag = 1
    nonfinite_out[env] = flag


def integrate_split(model, dt, q, qd, qdd, nonfinite_in, q_out, qd_out, nonfinite_out):
    """Tape-safe :func:`integrate` (same arguments and result): root and joints in separate
    launches, the finiteness flag in a third launch that the tape does not record."""
    n = q.shape[0]
    wp.launch(_integrate_root, dim=n, inputs=[float(dt), q, qd, qdd], outputs=[q_out, qd_out], device=q.device)
    if model.num_bodies > 1:
        wp.launch(_integrate_joints, dim=(n, model.num_bodies - 1), inputs=[float(dt), q, qd, qdd],
                  outputs=[q_out, qd_out], device=q.device)
    wp.launch(_finite_flag, dim=n, inputs=[q_out, qd_out, nonfinite_in], outputs=[nonfinite_out],
              device=q.device, record_tape=False)
