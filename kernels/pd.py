"""Stable PD control of the ball joints (Tan, Liu and Turk 2011), folded into the dynamics.

For ball joint ``b`` with rotation ``q`` (relative to its parent), angular velocity ``w`` (child
frame) and target ``q*``, the PD torque evaluated at the *next* step's state is

    tau = kp (e - dt w_next) - kd w_next,   e = log(q^-1 q*)  (rotation vector, child frame),
    w_next = w + dt a,

which splits into an explicit part ``kp (e - dt w) - kd w`` (clamped per axis to the joint's
torque limit) and an implicit part ``-(kd dt + kp dt^2) a`` that the articulated-body algorithm
takes as extra joint inertia (like armature). Only the explicit part is clamped (per axis, to the
joint's torque limit); the implicit part is kept, so a saturated joint still feels the damping
``-(kd dt + kp dt^2) a`` beyond the limit (it approaches its target more slowly than a
torque-limited motor would). Dropping the implicit part on saturated axes instead makes high-gain
joints chatter and diverge at the default rate (tested), so we keep the stable variant. A non-finite
target gives NaN torques: the env's state goes NaN and its ``nonfinite`` flag is set.

Joint limits (one-sided, compliant, implicit like the PD). With ``r = log(q)`` the rotation vector
of the joint's rotation relative to its parent (its components are the per-axis angles that
``BodySpec.joint_range`` bounds, about the body's X, Y, Z axes) and range ``[lo_k, hi_k]`` on
axis ``k``, an axis beyond its range (``r_k > hi_k`` or ``r_k < lo_k``) gets, on top of the PD,

    tau_k = -kl (r_k + dt w_next,k - bound_k) - cl w_next,k
          = [-kl (r_k - bound_k) - (cl + kl dt) w_k]  -  (cl dt + kl dt^2) a_k,

using ``w_k`` as the rate of ``r_k`` (exact for rotations about one axis, first order otherwise).
The bracket is added to the joint torque (not clamped: the limit is passive, not a motor) and
``cl dt + kl dt^2`` to that axis's joint inertia. Axes inside their range get nothing added, so
their torques and inertias are bit for bit those without limits. Axes whose range covers
``[-pi, pi]`` can never be beyond it.
"""

from __future__ import annotations

import warp as wp

from .kinematics import load_joint_quat, load_joint_vel
from .spatial import quat_from_wxyz, quat_log


@wp.kernel
def _stable_pd(
    # Model:
    joint_kp: wp.array(dtype=float),
    joint_kd: wp.array(dtype=float),
    joint_torque_limit: wp.array(dtype=float),
    joint_limit_lo: wp.array(dtype=wp.vec3),
    joint_limit_hi: wp.array(dtype=wp.vec3),
    limits_on: int,
    limit_stiffness: float,
    limit_damping: float,
    dt: float,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    # Control in:
    joint_target_in: wp.array3d(dtype=float),
    # Out:
    tau_out: wp.array2d(dtype=float),
    joint_inertia_out: wp.array2d(dtype=wp.vec3),
):
    env, b = wp.tid()
    if b == 0:
        for i in range(6):
            tau_out[env, i] = 0.0
        joint_inertia_out[env, 0] = wp.vec3()
        return
    kp = joint_kp[b]
    kd = joint_kd[b]
    lim = joint_torque_limit[b]
    qj = load_joint_quat(q_in, env, b)
    w = load_joint_vel(qd_in, env, b)
    t = b - 1
    qt = quat_from_wxyz(
        joint_target_in[env, t, 0], joint_target_in[env, t, 1], joint_target_in[env, t, 2], joint_target_in[env, t, 3]
    )
    ok = wp.isfinite(qt[0]) and wp.isfinite(qt[1]) and wp.isfinite(qt[2]) and wp.isfinite(qt[3])
    qt = wp.normalize(qt)
    e = quat_log(wp.quat_inverse(qj) * qt)
    tau = kp * (e - dt * w) - kd * w
    # a non-finite target makes the env's state non-finite, so the integrator flags it; the NaN
    # is applied after the clamp (wp.clamp maps NaN to the lower bound)
    bad = float(0.0)
    if not ok:
        bad = wp.nan
    j = 6 + 3 * (b - 1)
    implicit = kd * dt + kp * dt * dt
    if limits_on == 0:
        for i in range(3):
            tau_out[env, j + i] = wp.clamp(tau[i], -lim, lim) + bad
        joint_inertia_out[env, b] = wp.vec3(implicit, implicit, implicit)
    else:
        r = quat_log(qj)
        lo = joint_limit_lo[b]
        hi = joint_limit_hi[b]
        lim_implicit = limit_damping * dt + limit_stiffness * dt * dt
        inertia = wp.vec3(implicit, implicit, implicit)
        for i in range(3):
            t_i = wp.clamp(tau[i], -lim, lim)
            beyond = float(0.0)
            over = False
            if r[i] > hi[i]:
                beyond = r[i] - hi[i]
                over = True
            if r[i] < lo[i]:
                beyond = r[i] - lo[i]
                over = True
            if over:
                t_i = t_i - limit_stiffness * beyond - (limit_damping + limit_stiffness * dt) * w[i]
                inertia[i] = implicit + lim_implicit
            tau_out[env, j + i] = t_i + bad
        joint_inertia_out[env, b] = inertia


def stable_pd(model, dt, q, qd, joint_target, tau, joint_inertia):
    """Explicit PD torques ``tau`` (N, nv; root entries 0) and implicit joint inertia per axis
    (N, B) vec3 [kg m^2] toward ``joint_target`` (N, B - 1, 4) w-x-y-z for a step of ``dt`` [s],
    plus the joint-limit torques and inertias when ``model.config.joint_limits`` is on."""
    n = q.shape[0]
    cfg = model.config
    wp.launch(
        _stable_pd,
        dim=(n, model.num_bodies),
        inputs=[model.joint_kp, model.joint_kd, model.joint_torque_limit, model.joint_limit_lo, model.joint_limit_hi,
                int(bool(cfg.joint_limits)), float(cfg.limit_stiffness), float(cfg.limit_damping),
                float(dt), q, qd, joint_target],
        outputs=[tau, joint_inertia],
        device=q.device,
    )
