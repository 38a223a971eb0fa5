"""Forward kinematics of the reduced-coordinate tree: body poses and velocities from ``q, qd``.

Generalized coordinates (MuJoCo's layout, bodies in depth-first order, parents first):
``q`` (N, 7 + 4 (B - 1)) = root position [m], root quaternion, one quaternion per other body
(its rotation relative to its parent), all w-x-y-z; ``qd`` (N, 6 + 3 (B - 1)) = root linear
velocity (world frame) [m/s], root angular velocity (root body frame) [rad/s], each ball joint's
angular velocity relative to its parent in the child frame [rad/s].
"""

from __future__ import annotations

import warp as wp

from .spatial import motion_parent_to_child, quat_from_wxyz


@wp.func
def load_joint_quat(q: wp.array2d(dtype=float), env: int, body: int):
    """Body ``body``'s joint quaternion (root: world orientation) from ``q`` (w-x-y-z storage)."""
    k = 3
    if body > 0:
        k = 7 + 4 * (body - 1)
    return wp.normalize(quat_from_wxyz(q[env, k], q[env, k + 1], q[env, k + 2], q[env, k + 3]))


@wp.func
def load_joint_vel(qd: wp.array2d(dtype=float), env: int, body: int):
    """Ball joint ``body`` (> 0) angular velocity, child frame [rad/s]."""
    k = 6 + 3 * (body - 1)
    return wp.vec3(qd[env, k], qd[env, k + 1], qd[env, k + 2])


@wp.kernel
def _kinematics(
    # Model:
    body_parent: wp.array(dtype=int),
    joint_offset: wp.array(dtype=wp.vec3),
    num_bodies: int,
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    # State out:
    body_pos_out: wp.array2d(dtype=wp.vec3),
    body_rot_out: wp.array2d(dtype=wp.quat),
    body_vel_out: wp.array2d(dtype=wp.spatial_vector),
    body_quat_wxyz_out: wp.array3d(dtype=float),
    body_lin_vel_out: wp.array2d(dtype=wp.vec3),
    body_ang_vel_out: wp.array2d(dtype=wp.vec3),
):
    env = wp.tid()
    for b in range(num_bodies):
        rot_j = load_joint_quat(q_in, env, b)
        pos = wp.vec3()
        rot = wp.quat_identity()
        vel = wp.spatial_vector()
        if b == 0:
            pos = wp.vec3(q_in[env, 0], q_in[env, 1], q_in[env, 2])
            rot = rot_j
            v_w = wp.vec3(qd_in[env, 0], qd_in[env, 1], qd_in[env, 2])
            w_b = wp.vec3(qd_in[env, 3], qd_in[env, 4], qd_in[env, 5])
            vel = wp.spatial_vector(w_b, wp.quat_rotate_inv(rot, v_w))
        else:
            p = body_parent[b]
            off = joint_offset[b]
            rot_p = body_rot_out[env, p]
            pos = body_pos_out[env, p] + wp.quat_rotate(rot_p, off)
            rot = wp.normalize(rot_p * rot_j)
            vel = motion_parent_to_child(rot_j, off, body_vel_out[env, p])
            vel = vel + wp.spatial_vector(load_joint_vel(qd_in, env, b), wp.vec3())
        body_pos_out[env, b] = pos
        body_rot_out[env, b] = rot
        body_vel_out[env, b] = vel
        body_quat_wxyz_out[env, b, 0] = rot[3]
        body_quat_wxyz_out[env, b, 1] = rot[0]
        body_quat_wxyz_out[env, b, 2] = rot[1]
        body_quat_wxyz_out[env, b, 3] = rot[2]
        body_ang_vel_out[env, b] = wp.quat_rotate(rot, wp.spatial_top(vel))
        body_lin_vel_out[env, b] = wp.quat_rotate(rot, wp.spatial_bottom(vel))


def kinematics(model, q, qd, body_pos, body_rot, body_vel, body_quat_wxyz, body_lin_vel, body_ang_vel):
    """Body world poses, body-frame spatial velocities and world velocities of every env.

    Outputs (N envs, B bodies): ``body_pos`` (N, B) vec3 origin [m], ``body_rot`` (N, B) Warp
    quaternion (x-y-z-w), ``body_vel`` (N, B) spatial velocity in body coordinates, and the public
    ``body_quat_wxyz`` (N, B, 4), ``body_lin_vel`` (origin velocity) and ``body_ang_vel`` (N, B)
    vec3, world frame.
    """
    wp.launch(
        _kinematics,
        dim=q.shape[0],
        inputs=[model.body_parent, model.joint_offset, model.num_bodies, q, qd],
        outputs=[body_pos, body_rot, body_vel, body_quat_wxyz, body_lin_vel, body_ang_vel],
        device=q.device,
    )


# -- tape-safe kinematics: one launch per tree depth level, no loops ---------------------------
# Used by the differentiable path (``Simulator(model, requires_grad=True)``). Each launch reads
# its parents' entries (written by the previous level's launch) and writes its own bodies'
# entries, so no array entry is overwritten after it was read and the adjoint of every launch
# is exact.


@wp.kernel
def _kinematics_root(
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    # Out:
    body_pos_out: wp.array2d(dtype=wp.vec3),
    body_rot_out: wp.array2d(dtype=wp.quat),
    body_vel_out: wp.array2d(dtype=wp.spatial_vector),
):
    env = wp.tid()
    rot = load_joint_quat(q_in, env, 0)
    v_w = wp.vec3(qd_in[env, 0], qd_in[env, 1], qd_in[env, 2])
    w_b = wp.vec3(qd_in[env, 3], qd_in[env, 4], qd_in[env, 5])
    body_pos_out[env, 0] = wp.vec3(q_in[env, 0], q_in[env, 1], q_in[env, 2])
    body_rot_out[env, 0] = rot
    body_vel_out[env, 0] = wp.spatial_vector(w_b, wp.quat_rotate_inv(rot, v_w))


@wp.kernel
def _kinematics_level(
    # Model:
    body_parent: wp.array(dtype=int),
    joint_offset: wp.array(dtype=wp.vec3),
    level_body: wp.array(dtype=int),
    # State in:
    q_in: wp.array2d(dtype=float),
    qd_in: wp.array2d(dtype=float),
    # Out (parents' entries read, this level's written):
    body_pos_out: wp.array2d(dtype=wp.vec3),
    body_rot_out: wp.array2d(dtype=wp.quat),
    body_vel_out: wp.array2d(dtype=wp.spatial_vector),
):
    env, i = wp.tid()
    b = level_body[i]
    p = body_parent[b]
    rot_j = load_joint_quat(q_in, env, b)
    off = joint_offset[b]
    rot_p = body_rot_out[env, p]
    body_pos_out[env, b] = body_pos_out[env, p] + wp.quat_rotate(rot_p, off)
    body_rot_out[env, b] = wp.normalize(rot_p * rot_j)
    vel = motion_parent_to_child(rot_j, off, body_vel_out[env, p])
    body_vel_out[env, b] = vel + wp.spatial_vector(load_joint_vel(qd_in, env, b), wp.vec3())


@wp.kernel
def _world_velocities(
    # In:
    body_rot_in: wp.array2d(dtype=wp.quat),
    body_vel_in: wp.array2d(dtype=wp.spatial_vector),
    # Out:
    body_quat_wxyz_out: wp.array3d(dtype=float),
    body_lin_vel_out: wp.array2d(dtype=wp.vec3),
    body_ang_vel_out: wp.array2d(dtype=wp.vec3),
):
    env, b = wp.tid()
    rot = body_rot_in[env, b]
    vel = body_vel_in[env, b]
    body_quat_wxyz_out[env, b, 0] = rot[3]
    body_quat_wxyz_out[env, b, 1] = rot[0]
    body_quat_wxyz_out[env, b, 2] = rot[1]
    body_quat_wxyz_out[env, b, 3] = rot[2]
    body_ang_vel_out[env, b] = wp.quat_rotate(rot, wp.spatial_top(vel))
    body_lin_vel_out[env, b] = wp.quat_rotate(rot, wp.spatial_bottom(vel))


def kinematics_levels(model, levels, q, qd, body_pos, body_rot, body_vel):
    """Tape-safe :func:`kinematics` of the internal fields only: ``body_pos`` (N, B) vec3 [m],
    ``body_rot`` (N, B) Warp quaternions, ``body_vel`` (N, B) body-frame spatial velocities.
    ``levels``: one int array of body indices per tree depth 1, 2, ... (the root is depth 0).
    One launch for the root and one per level."""
    n = q.shape[0]
    wp.launch(_kinematics_root, dim=n, inputs=[q, qd], outputs=[body_pos, body_rot, body_vel], device=q.device)
    for level in levels:
        wp.launch(
            _kinematics_level,
            dim=(n, level.shape[0]),
            inputs=[model.body_parent, model.joint_offset, level, q, qd],
            outputs=[body_pos, body_rot, body_vel],
            device=q.device,
        )


def world_velocities(body_rot, body_vel, body_quat_wxyz, body_lin_vel, body_ang_vel):
    """The public pose fields from the internal ones: ``body_quat_wxyz`` (N, B, 4) w-x-y-z and
    world ``body_lin_vel`` / ``body_ang_vel`` (N, B) vec3 [m/s], [rad/s]. One launch."""
    wp.launch(
        _world_velocities,
        dim=body_rot.shape,
        inputs=[body_rot, body_vel],
        outputs=[body_quat_wxyz, body_lin_vel, body_ang_vel],
        device=body_rot.device,
    )
