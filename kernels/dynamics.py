"""Forward dynamics: Featherstone's articulated-body algorithm (ABA), one thread per env.

Bodies are in depth-first order (every parent before its child); the root is a free (6-DoF)
joint, the others ball joints with motion subspace ``S = [I3; 0]`` in the child frame. ABA runs
in body coordinates; the root's acceleration is converted to MuJoCo's ``qacc`` convention
(linear: world acceleration of the root origin; angular: body frame).

Implicit terms enter as extra inertia, like armature: ``joint_inertia`` (per ball joint axis,
added to the 3x3 ``D = S^T IA S`` on its diagonal; stable PD and implicit damping) and ``body_inertia_ext``
(a spatial inertia per body added to the articulated inertia; implicit contact terms).
"""

from __future__ import annotations

import warp as wp

from .kinematics import load_joint_quat, load_joint_vel
from .spatial import (
    cross_force,
    cross_motion,
    force_child_to_parent,
    inertia_child_to_parent,
    motion_parent_to_child,
    solve_spatial,
    spatial_block,
)


@wp.kernel
def _body_forces(
    # Model:
    body_mass: wp.array(dtype=float),
    body_com: wp.array(dtype=wp.vec3),
    gravity: wp.vec3,
    num_bodies: int,
    # State in:
    body_rot_in: wp.array2d(dtype=wp.quat),
    # Control in:
    root_wrench_in: wp.array2d(dtype=float),
    # Out:
    body_f_ext_out: wp.array2d(dtype=wp.spatial_vector),
):
    env, b = wp.tid()
    rot = body_rot_in[env, b]
    c = body_com[b]
    f = wp.quat_rotate_inv(rot, gravity * body_mass[b])
    n = wp.cross(c, f)
    if b == 0:
        fr = wp.quat_rotate_inv(rot, wp.vec3(root_wrench_in[env, 0], root_wrench_in[env, 1], root_wrench_in[env, 2]))
        tr = wp.quat_rotate_inv(rot, wp.vec3(root_wrench_in[env, 3], root_wrench_in[env, 4], root_wrench_in[env, 5]))
        f = f + fr
        n = n + tr + wp.cross(c, fr)
    body_f_ext_out[env, b] = wp.spatial_vector(n, f)


def body_forces(model, gravity, body_rot, root_wrench, body_f_ext):
    """Gravity on every body's CoM plus the root wrench, as body-frame spatial forces about the
    body origin, written to ``body_f_ext`` (N, B). ``root_wrench`` (N, 6): force [N] then torque
    [N m], world frame, applied at the root body's centre of mass."""
    n, b = body_f_ext.shape
    wp.launch(
        _body_forces,
        dim=(n, b),
        inputs=[model.body_mass, model.body_com, gravity, model.num_bodies, body_rot, root_wrench],
        outputs=[body_f_ext],
        device=body_f_ext.device,
    )


@wp.kernel
def _aba(
    # Model:
    body_parent: wp.array(dtype=int),
    joint_offset: wp.array(dtype=wp.vec3),
    body_inertia: wp.array(dtype=wp.spatial_matrix),
    joint_armature: wp.array(dtype=float),
    joint_damping: wp.array(dtype=float),
    num_bodies: int,
    damping_dt: float,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    body_rot_in: wp.array2d(dtype=wp.quat),
    body_vel_in: wp.array2d(dtype=wp.spatial_vector),
    # Forces in:
    tau_in: wp.array2d(dtype=float),
    joint_inertia_in: wp.array2d(dtype=wp.vec3),
    body_f_ext_in: wp.array2d(dtype=wp.spatial_vector),
    body_inertia_ext_in: wp.array2d(dtype=wp.spatial_matrix),
    # Scratch out:
    art_inertia_out: wp.array2d(dtype=wp.spatial_matrix),
    art_bias_out: wp.array2d(dtype=wp.spatial_vector),
    vel_product_out: wp.array2d(dtype=wp.spatial_vector),
    d_inv_out: wp.array2d(dtype=wp.mat33),
    u_out: wp.array2d(dtype=wp.vec3),
    acc_out: wp.array2d(dtype=wp.spatial_vector),
    # Out:
    qdd_out: wp.array2d(dtype=float),
):
    env = wp.tid()
    # pass 1 (root to leaves): bias forces and velocity-product accelerations
    for b in range(num_bodies):
        v = body_vel_in[env, b]
        inertia = body_inertia[b]
        art_inertia_out[env, b] = inertia + body_inertia_ext_in[env, b]
        art_bias_out[env, b] = cross_force(v, inertia * v) - body_f_ext_in[env, b]
        c = wp.spatial_vector()
        if b > 0:
            c = cross_motion(v, wp.spatial_vector(load_joint_vel(qd_in, env, b), wp.vec3()))
        else:
            # the free joint's generalized force: world force at the origin, body-frame torque
            f_root = wp.vec3(tau_in[env, 0], tau_in[env, 1], tau_in[env, 2])
            n_root = wp.vec3(tau_in[env, 3], tau_in[env, 4], tau_in[env, 5])
            art_bias_out[env, b] -= wp.spatial_vector(n_root, wp.quat_rotate_inv(body_rot_in[env, 0], f_root))
        vel_product_out[env, b] = c
    # pass 2 (leaves to root): articulated inertias and bias forces
    for k in range(num_bodies - 1):
        b = num_bodies - 1 - k
        ia = art_inertia_out[env, b]
        pa = art_bias_out[env, b]
        ut = spatial_block(ia, 0, 0)
        ub = spatial_block(ia, 3, 0)
        passive = joint_armature[b] + joint_damping[b] * damping_dt
        d = ut + wp.diag(wp.vec3(passive, passive, passive) + joint_inertia_in[env, b])
        d_inv = wp.inverse(d)
        j = 6 + 3 * (b - 1)
        qdj = load_joint_vel(qd_in, env, b)
        tau = wp.vec3(tau_in[env, j], tau_in[env, j + 1], tau_in[env, j + 2]) - joint_damping[b] * qdj
        u = tau - wp.spatial_top(pa)
        d_inv_out[env, b] = d_inv
        u_out[env, b] = u
        # Ia = IA - U D^-1 U^T, pa' = pA + Ia c + U D^-1 u, with U = [ut; ub]
        a11 = ut * d_inv * wp.transpose(ut)
        a12 = ut * d_inv * wp.transpose(ub)
        a22 = ub * d_inv * wp.transpose(ub)
        ia_red = ia
        for r in range(3):
            for s in range(3):
                ia_red[r, s] = ia_red[r, s] - a11[r, s]
                ia_red[r, s + 3] = ia_red[r, s + 3] - a12[r, s]
                ia_red[r + 3, s] = ia_red[r + 3, s] - a12[s, r]
                ia_red[r + 3, s + 3] = ia_red[r + 3, s + 3] - a22[r, s]
        du = d_inv * u
        pa_red = pa + ia_red * vel_product_out[env, b] + wp.spatial_vector(ut * du, ub * du)
        p = body_parent[b]
        rot_j = load_joint_quat(q_in, env, b)
        off = joint_offset[b]
        art_inertia_out[env, p] += inertia_child_to_parent(rot_j, off, ia_red)
        art_bias_out[env, p] += force_child_to_parent(rot_j, off, pa_red)
    # root: free joint, a0 = -IA0^-1 pA0 (body coordinates)
    a0 = -solve_spatial(art_inertia_out[env, 0], art_bias_out[env, 0])
    acc_out[env, 0] = a0
    rot0 = body_rot_in[env, 0]
    v0 = body_vel_in[env, 0]
    lin = wp.quat_rotate(rot0, wp.spatial_bottom(a0) + wp.cross(wp.spatial_top(v0), wp.spatial_bottom(v0)))
    ang = wp.spatial_top(a0)
    for i in range(3):
        qdd_out[env, i] = lin[i]
        qdd_out[env, 3 + i] = ang[i]
    # pass 3 (root to leaves): accelerations
    for b in range(1, num_bodies):
        p = body_parent[b]
        rot_j = load_joint_quat(q_in, env, b)
        a = motion_parent_to_child(rot_j, joint_offset[b], acc_out[env, p]) + vel_product_out[env, b]
        ia = art_inertia_out[env, b]
        ut = spatial_block(ia, 0, 0)
        ub = spatial_block(ia, 3, 0)
        uta = wp.transpose(ut) * wp.spatial_top(a) + wp.transpose(ub) * wp.spatial_bottom(a)
        qdd = d_inv_out[env, b] * (u_out[env, b] - uta)
        acc_out[env, b] = a + wp.spatial_vector(qdd, wp.vec3())
        j = 6 + 3 * (b - 1)
        for i in range(3):
            qdd_out[env, j + i] = qdd[i]


def aba(model, scratch, damping_dt, q, qd, body_rot, body_vel, tau, joint_inertia, body_f_ext, body_inertia_ext, qdd):
    """Generalized accelerations ``qdd`` (N, 6 + 3 (B - 1)) of every env.

    ``tau`` (N, nv) generalized forces (MuJoCo's ``qfrc_applied``: root entries are a world-frame
    force at the root origin [N] and a root-frame torque [N m]); ``joint_inertia`` (N, B) vec3 extra inertia per ball joint axis
    [kg m^2]; ``body_f_ext`` (N, B) external spatial forces in body coordinates;
    ``body_inertia_ext`` (N, B) extra spatial inertia in body coordinates. Passive joint damping
    ``-damping * qd`` is applied, and ``damping * damping_dt`` added to the joint inertia
    (``damping_dt = dt`` for implicit damping, 0 for the plain dynamics).
    """
    wp.launch(
        _aba,
        dim=q.shape[0],
        inputs=[
            model.body_parent, model.joint_offset, model.body_inertia, model.joint_armature,
            model.joint_damping, model.num_bodies, float(damping_dt),
            q, qd, body_rot, body_vel, tau, joint_inertia, body_f_ext, body_inertia_ext,
        ],
        outputs=[
            scratch.art_inertia, scratch.art_bias, scratch.vel_product, scratch.d_inv, scratch.u,
            scratch.acc, qdd,
        ],
        device=q.device,
    )


# -- tape-safe ABA: one launch per pass and tree depth level, no loops ----------------------
# The same algorithm as ``_aba`` for the differentiable path (``Simulator(model,
# requires_grad=True)``): ``_aba_bias`` (all bodies), ``_aba_inward`` once per depth level from
# the deepest up (each body's articulated inertia and bias are final when its level runs, and it
# adds its contribution into its parent's entries with ``+=``), ``_aba_root`` (the free joint's
# solve), ``_aba_outward`` once per level from depth 1 down. No entry of any array is written
# after it was read, and no kernel has a dynamic loop, so every launch's adjoint is exact.

mat63 = wp.types.matrix(shape=(6, 3), dtype=wp.float32)


@wp.func
def _joint_columns(ia: wp.spatial_matrix):
    """``U = IA S`` for a ball joint (``S = [I3; 0]``): the first three columns of ``ia``."""
    return mat63(
        ia[0, 0], ia[0, 1], ia[0, 2],
        ia[1, 0], ia[1, 1], ia[1, 2],
        ia[2, 0], ia[2, 1], ia[2, 2],
        ia[3, 0], ia[3, 1], ia[3, 2],
        ia[4, 0], ia[4, 1], ia[4, 2],
        ia[5, 0], ia[5, 1], ia[5, 2],
    )


@wp.kernel
def _aba_bias(
    # Model:
    body_inertia: wp.array(dtype=wp.spatial_matrix),
    # State in:
    qd_in: wp.array2d(dtype=float),
    body_vel_in: wp.array2d(dtype=wp.spatial_vector),
    # Forces in:
    body_f_ext_in: wp.array2d(dtype=wp.spatial_vector),
    body_inertia_ext_in: wp.array2d(dtype=wp.spatial_matrix),
    # Out:
    art_inertia_out: wp.array2d(dtype=wp.spatial_matrix),
    art_bias_out: wp.array2d(dtype=wp.spatial_vector),
    vel_product_out: wp.array2d(dtype=wp.spatial_vector),
):
    env, b = wp.tid()
    v = body_vel_in[env, b]
    inertia = body_inertia[b]
    art_inertia_out[env, b] = inertia + body_inertia_ext_in[env, b]
    art_bias_out[env, b] = cross_force(v, inertia * v) - body_f_ext_in[env, b]
    wj = wp.vec3()
    if b > 0:
        wj = load_joint_vel(qd_in, env, b)
    vel_product_out[env, b] = cross_motion(v, wp.spatial_vector(wj, wp.vec3()))


@wp.kernel
def _aba_inward(
    # Model:
    body_parent: wp.array(dtype=int),
    joint_offset: wp.array(dtype=wp.vec3),
    joint_armature: wp.array(dtype=float),
    joint_damping: wp.array(dtype=float),
    damping_dt: float,
    level_body: wp.array(dtype=int),
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    # Forces in:
    tau_in: wp.array2d(dtype=float),
    joint_inertia_in: wp.array2d(dtype=wp.vec3),
    vel_product_in: wp.array2d(dtype=wp.spatial_vector),
    # Out (this level's entries read, parents' accumulated):
    art_inertia_out: wp.array2d(dtype=wp.spatial_matrix),
    art_bias_out: wp.array2d(dtype=wp.spatial_vector),
    d_inv_out: wp.array2d(dtype=wp.mat33),
    u_out: wp.array2d(dtype=wp.vec3),
):
    env, i = wp.tid()
    b = level_body[i]
    ia = art_inertia_out[env, b]
    pa = art_bias_out[env, b]
    uu = _joint_columns(ia)
    passive = joint_armature[b] + joint_damping[b] * damping_dt
    d = spatial_block(ia, 0, 0) + wp.diag(wp.vec3(passive, passive, passive) + joint_inertia_in[env, b])
    d_inv = wp.inverse(d)
    j = 6 + 3 * (b - 1)
    tau = wp.vec3(tau_in[env, j], tau_in[env, j + 1], tau_in[env, j + 2]) - joint_damping[b] * load_joint_vel(qd_in, env, b)
    u = tau - wp.spatial_top(pa)
    d_inv_out[env, b] = d_inv
    u_out[env, b] = u
    # Ia = IA - U D^-1 U^T, pa' = pA + Ia c + U D^-1 u
    ia_red = ia - uu * d_inv * wp.transpose(uu)
    pa_red = pa + ia_red * vel_product_in[env, b] + uu * (d_inv * u)
    p = body_parent[b]
    rot_j = load_joint_quat(q_in, env, b)
    off = joint_offset[b]
    art_inertia_out[env, p] += inertia_child_to_parent(rot_j, off, ia_red)
    art_bias_out[env, p] += force_child_to_parent(rot_j, off, pa_red)


@wp.kernel
def _aba_root(
    # State in:
    body_rot_in: wp.array2d(dtype=wp.quat),
    body_vel_in: wp.array2d(dtype=wp.spatial_vector),
    # Forces in:
    tau_in: wp.array2d(dtype=float),
    art_inertia_in: wp.array2d(dtype=wp.spatial_matrix),
    art_bias_in: wp.array2d(dtype=wp.spatial_vector),
    # Out:
    acc_out: wp.array2d(dtype=wp.spatial_vector),
    qdd_out: wp.array2d(dtype=float),
):
    env = wp.tid()
    rot0 = body_rot_in[env, 0]
    # the free joint's generalized force: world force at the origin, body-frame torque
    f_root = wp.vec3(tau_in[env, 0], tau_in[env, 1], tau_in[env, 2])
    n_root = wp.vec3(tau_in[env, 3], tau_in[env, 4], tau_in[env, 5])
    pa0 = art_bias_in[env, 0] - wp.spatial_vector(n_root, wp.quat_rotate_inv(rot0, f_root))
    a0 = -solve_spatial(art_inertia_in[env, 0], pa0)
    acc_out[env, 0] = a0
    v0 = body_vel_in[env, 0]
    lin = wp.quat_rotate(rot0, wp.spatial_bottom(a0) + wp.cross(wp.spatial_top(v0), wp.spatial_bottom(v0)))
    ang = wp.spatial_top(a0)
    for k in range(3):
        qdd_out[env, k] = lin[k]
        qdd_out[env, 3 + k] = ang[k]


@wp.kernel
def _aba_outward(
    # Model:
    body_parent: wp.array(dtype=int),
    joint_offset: wp.array(dtype=wp.vec3),
    level_body: wp.array(dtype=int),
    # State in:
    q_in: wp.array2d(dtype=float),
    # In:
    art_inertia_in: wp.array2d(dtype=wp.spatial_matrix),
    vel_product_in: wp.array2d(dtype=wp.spatial_vector),
    d_inv_in: wp.array2d(dtype=wp.mat33),
    u_in: wp.array2d(dtype=wp.vec3),
    # Out (parents' entries read, this level's written):
    acc_out: wp.array2d(dtype=wp.spatial_vector),
    qdd_out: wp.array2d(dtype=float),
):
    env, i = wp.tid()
    b = level_body[i]
    p = body_parent[b]
    rot_j = load_joint_quat(q_in, env, b)
    a = motion_parent_to_child(rot_j, joint_offset[b], acc_out[env, p]) + vel_product_in[env, b]
    uta = wp.transpose(_joint_columns(art_inertia_in[env, b])) * a
    qdd = d_inv_in[env, b] * (u_in[env, b] - wp.vec3(uta[0], uta[1], uta[2]))
    acc_out[env, b] = a + wp.spatial_vector(qdd, wp.vec3())
    j = 6 + 3 * (b - 1)
    for k in range(3):
        qdd_out[env, j + k] = qdd[k]


def aba_levels(model, levels, scratch, damping_dt, q, qd, body_rot, body_vel, tau, joint_inertia, body_f_ext,
               body_inertia_ext, qdd):
    """Tape-safe :func:`aba` (same arguments and result, plus ``levels``: one int array of body
    indices per tree depth 1, 2, ...): ``2 + 2 D`` launches for a tree of depth ``D``."""
    n, nb = body_rot.shape
    dev = q.device
    wp.launch(_aba_bias, dim=(n, nb), inputs=[model.body_inertia, qd, body_vel, body_f_ext, body_inertia_ext],
              outputs=[scratch.art_inertia, scratch.art_bias, scratch.vel_product], device=dev)
    for level in reversed(levels):
        wp.launch(
            _aba_inward,
            dim=(n, level.shape[0]),
            inputs=[model.body_parent, model.joint_offset, model.joint_armature, model.joint_damping,
                    float(damping_dt), level, q, qd, tau, joint_inertia, scratch.vel_product],
            outputs=[scratch.art_inertia, scratch.art_bias, scratch.d_inv, scratch.u],
            device=dev,
        )
    wp.launch(_aba_root, dim=n, inputs=[body_rot, body_vel, tau, scratch.art_inertia, scratch.art_bias],
              outputs=[scratch.acc, qdd], device=dev)
    for level in levels:
        wp.launch(
            _aba_outward,
            dim=(n, level.shape[0]),
            inputs=[model.body_parent, model.joint_offset, level, q, scratch.art_inertia, scratch.vel_product,
                    scratch.d_inv, scratch.u],
            outputs=[scratch.acc, qdd],
            device=dev,
        )
