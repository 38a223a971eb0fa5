"""Compliant ground contact with regularized Coulomb friction, linearized implicitly.

Contact points: every geom's lowest-point candidates, as spheres of radius ``r`` around a
point fixed in the body (sphere: its centre; capsule: its two end-sphere centres; box: its 8
corners with ``r = 0``). The ground is the plane ``z = ground_height`` with normal ``n = +Z``.

For a point with penetration ``d = ground_height - (p_z - r) > 0`` and contact-point velocity
``v`` (world), the normal force (N) and friction (N) are

    f_n = k d - (c + k dt) v_n               (explicit part, spring-damper)
    f_t = -c_t v_t,  c_t = mu max(f_n, 0) / max(|v_t|, v_eps)   (regularized Coulomb, lagged)

and the implicit parts enter the articulated-body algorithm as a "virtual mass" tensor at the
contact point, ``m_n n n^T + m_t (I - n n^T)`` with ``m_n = c dt + k dt^2`` and ``m_t = c_t dt``
(while the point penetrates, ``d > 0``): the forces then act on the end-of-step velocity (``f_n`` on the
end-of-step depth too), which keeps stiff contacts on light bodies stable and lets friction
slow a sliding point to rest but never reverse it within a step. While sliding (``|v_t| >
v_eps``) the friction magnitude is ``mu f_n |v_t,next| / |v_t|``, i.e. Coulomb's ``mu f_n`` up
to the step's velocity change. The contact is on exactly while ``d > 0``, so the damper may
pull (briefly resist separation) while a point is still inside the ground: clamping ``f_n`` at 0
instead switches the contact on and off at alternate steps (a period-2 bounce of amplitude
``g dt / 2`` in velocity for resting bodies) because the clamp would see only the explicit part.
"""

from __future__ import annotations

import warp as wp

from .spatial import point_inertia

MAX_POINTS_PER_BODY = wp.constant(16)
"""Most contact points one body may have (Warp unrolls loops up to 16 iterations)."""


@wp.kernel
def _ground_contact(
    # Model:
    body_point_start: wp.array(dtype=int),
    body_point_count: wp.array(dtype=int),
    point_pos: wp.array(dtype=wp.vec3),
    point_radius: wp.array(dtype=float),
    point_mu: wp.array(dtype=float),
    stiffness: float,
    damping: float,
    vel_eps: float,
    ground_height: float,
    dt: float,
    # State in:
    body_pos_in: wp.array2d(dtype=wp.vec3),
    body_rot_in: wp.array2d(dtype=wp.quat),
    body_vel_in: wp.array2d(dtype=wp.spatial_vector),
    # Out:
    body_f_ext_out: wp.array2d(dtype=wp.spatial_vector),
    body_inertia_ext_out: wp.array2d(dtype=wp.spatial_matrix),
    contact_depth_out: wp.array2d(dtype=float),
):
    env, b = wp.tid()
    rot = body_rot_in[env, b]
    origin = body_pos_in[env, b]
    vel = body_vel_in[env, b]
    w_b = wp.spatial_top(vel)
    v_b = wp.spatial_bottom(vel)
    f_sum = wp.spatial_vector()
    i_sum = wp.spatial_matrix()
    deepest = float(0.0)
    start = body_point_start[b]
    count = body_point_count[b]
    # a loop of constant trip count (unrolled by Warp), so that its adjoint is exact; the
    # iterations past the body's point count do nothing
    for k in range(MAX_POINTS_PER_BODY):
        if k < count:
            pt = start + k
            r = point_radius[pt]
            # contact point: the sphere's lowest point, in body coordinates
            p_w = origin + wp.quat_rotate(rot, point_pos[pt]) - wp.vec3(0.0, 0.0, r)
            depth = ground_height - p_w[2]
            if depth > 0.0:
                rb = wp.quat_rotate_inv(rot, p_w - origin)
                v_w = wp.quat_rotate(rot, v_b + wp.cross(w_b, rb))
                m_n = damping * dt + stiffness * dt * dt
                fn = stiffness * depth - (damping + stiffness * dt) * v_w[2]
                deepest = wp.max(deepest, depth)
                mu = point_mu[pt]
                vt = wp.vec3(v_w[0], v_w[1], 0.0)
                speed = wp.length(vt)
                c_t = mu * wp.max(fn, 0.0) / wp.max(speed, vel_eps)
                ft = vt * (-c_t)
                m_t = c_t * dt
                f_w = wp.vec3(ft[0], ft[1], fn)
                f_local = wp.quat_rotate_inv(rot, f_w)
                f_sum = f_sum + wp.spatial_vector(wp.cross(rb, f_local), f_local)
                m_w = wp.mat33(m_t, 0.0, 0.0, 0.0, m_t, 0.0, 0.0, 0.0, m_n)
                rm = wp.quat_to_matrix(rot)
                m_local = wp.transpose(rm) * m_w * rm
                i_sum = i_sum + point_inertia(m_local, rb)
    body_f_ext_out[env, b] += f_sum
    body_inertia_ext_out[env, b] = i_sum
    contact_depth_out[env, b] = deepest


def ground_contact(model, config, dt, body_pos, body_rot, body_vel, body_f_ext, body_inertia_ext, contact_depth):
    """Add every body's ground-contact wrench (body coordinates, about the body origin) to
    ``body_f_ext`` (N, B), write its implicit virtual inertia to ``body_inertia_ext`` (N, B) and
    its deepest active penetration [m] to ``contact_depth`` (N, B)."""
    n, b = body_f_ext.shape
    wp.launch(
        _ground_contact,
        dim=(n, b),
        inputs=[
            model.body_point_start, model.body_point_count, model.point_pos, model.point_radius,
            model.point_mu, float(config.contact_stiffness), float(config.contact_damping),
            float(config.friction_vel_eps), float(config.ground_height), float(dt),
            body_pos, body_rot, body_vel,
        ],
        outputs=[body_f_ext, body_inertia_ext, contact_depth],
        device=body_f_ext.device,
    )
