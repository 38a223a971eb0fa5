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
