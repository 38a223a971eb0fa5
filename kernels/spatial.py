"""Spatial (6-D) algebra as ``wp.func`` helpers, Featherstone's conventions.

* A spatial motion vector is ``(angular; linear)``: ``wp.spatial_vector(wx, wy, wz, vx, vy, vz)``
  with ``v`` the velocity of the point at the frame's origin. A spatial force is
  ``(torque about the origin; force)``.
* A body's frame has its origin at the body's joint (the parent-to-child joint) and is rotated
  by the body's world rotation; all per-body spatial quantities of the simulator are expressed
  in that frame ("body coordinates").
* The transform from a parent frame to a child frame is given by ``rot`` (the child's rotation
  relative to the parent, a Warp quaternion x-y-z-w: it maps child coordinates to parent
  coordinates) and ``off`` (the child origin in parent coordinates) [m].
* Quaternions inside kernels are Warp's x-y-z-w; the project's arrays are w-x-y-z and are
  converted by :func:`quat_from_wxyz` / :func:`quat_to_wxyz` at the array boundary.
"""

from __future__ import annotations

import warp as wp


@wp.func
def quat_from_wxyz(w: float, x: float, y: float, z: float):
    """Warp quaternion (x-y-z-w storage) from w-x-y-z components."""
    return wp.quat(x, y, z, w)


@wp.func
def skew(v: wp.vec3):
    """The cross-product matrix ``[v]x`` with ``[v]x u = v x u``."""
    return wp.mat33(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)


@wp.func
def blocks_to_spatial(a: wp.mat33, b: wp.mat33, c: wp.mat33, d: wp.mat33):
    """The 6x6 matrix ``[[a, b], [c, d]]``."""
    m = wp.spatial_matrix()
    for i in range(3):
        for j in range(3):
            m[i, j] = a[i, j]
            m[i, j + 3] = b[i, j]
            m[i + 3, j] = c[i, j]
            m[i + 3, j + 3] = d[i, j]
    return m


@wp.func
def spatial_block(m: wp.spatial_matrix, i0: int, j0: int):
    """The 3x3 block of ``m`` starting at row ``i0``, column ``j0``."""
    return wp.mat33(
        m[i0, j0], m[i0, j0 + 1], m[i0, j0 + 2],
        m[i0 + 1, j0], m[i0 + 1, j0 + 1], m[i0 + 1, j0 + 2],
        m[i0 + 2, j0], m[i0 + 2, j0 + 1], m[i0 + 2, j0 + 2],
    )


@wp.func
def motion_parent_to_child(rot: wp.quat, off: wp.vec3, m: wp.spatial_vector):
    """Express a motion vector given in the parent frame in the child frame."""
    w = wp.spatial_top(m)
    v = wp.spatial_bottom(m)
    return wp.spatial_vector(wp.quat_rotate_inv(rot, w), wp.quat_rotate_inv(rot, v + wp.cross(w, off)))


@wp.func
def force_child_to_parent(rot: wp.quat, off: wp.vec3, f: wp.spatial_vector):
    """Express a force vector given in the child frame in the parent frame."""
    fl = wp.quat_rotate(rot, wp.spatial_bottom(f))
    n = wp.quat_rotate(rot, wp.spatial_top(f)) + wp.cross(off, fl)
    return wp.spatial_vector(n, fl)


@wp.func
def motion_transform_matrix(rot: wp.quat, off: wp.vec3):
    """The 6x6 motion transform ``X`` (parent -> child): ``[[R^T, 0], [-R^T [off]x, R^T]]``."""
    rt = wp.transpose(wp.quat_to_matrix(rot))
    z = wp.mat33(0.0)
    return blocks_to_spatial(rt, z, -rt * skew(off), rt)


@wp.func
def inertia_child_to_parent(rot: wp.quat, off: wp.vec3, inertia: wp.spatial_matrix):
    """Express a spatial (articulated) inertia given in the child frame in the parent: ``X^T I X``."""
    x = motion_transform_matrix(rot, off)
    return wp.transpose(x) * inertia * x


@wp.func
def cross_motion(v: wp.spatial_vector, m: wp.spatial_vector):
    """Spatial cross product of motion vectors ``v x m``."""
    w = wp.spatial_top(v)
    u = wp.spatial_bottom(v)
    mw = wp.spatial_top(m)
    mu = wp.spatial_bottom(m)
    return wp.spatial_vector(wp.cross(w, mw), wp.cross(w, mu) + wp.cross(u, mw))


@wp.func
def cross_force(v: wp.spatial_vector, f: wp.spatial_vector):
    """Spatial cross product of a motion and a force vector ``v x* f``."""
    w = wp.spatial_top(v)
    u = wp.spatial_bottom(v)
    fn = wp.spatial_top(f)
    ff = wp.spatial_bottom(f)
    return wp.spatial_vector(wp.cross(w, fn) + wp.cross(u, ff), wp.cross(w, ff))


@wp.func
def point_inertia(m: wp.mat33, r: wp.vec3):
    """Spatial inertia of a 3x3 mass tensor ``m`` [kg] located at point ``r`` (body frame) [m].

    ``[[-[r]x m [r]x, [r]x m], [-m [r]x, m]]``: the inertia about the origin of a point whose
    linear motion resists with ``m`` (used for implicit contact damping, the "virtual mass").
    """
    rx = skew(r)
    return blocks_to_spatial(-(rx * m * rx), rx * m, -(m * rx), m)


@wp.func
def solve_spatial(a: wp.spatial_matrix, b: wp.spatial_vector):
    """Solve ``a x = b`` for a symmetric positive definite 6x6 ``a`` by 3x3 block elimination.

    With ``a = [[A, B], [B^T, C]]``: ``x_top = S^-1 (b_top - B C^-1 b_bot)``,
    ``S = A - B C^-1 B^T`` (the Schur complement), ``x_bot = C^-1 (b_bot - B^T x_top)``.
    """
    aa = spatial_block(a, 0, 0)
    bb = spatial_block(a, 0, 3)
    cc = spatial_block(a, 3, 3)
    ci = wp.inverse(cc)
    bt = wp.spatial_top(b)
    bl = wp.spatial_bottom(b)
    s = aa - bb * ci * wp.transpose(bb)
    xt = wp.inverse(s) * (bt - bb * (ci * bl))
    xb = ci * (bl - wp.transpose(bb) * xt)
    return wp.spatial_vector(xt, xb)


@wp.func
def quat_log(q: wp.quat):
    """Rotation vector (axis times angle, |angle| <= pi) of a unit quaternion [rad]."""
    qq = q
    if qq[3] < 0.0:
        qq = -qq
    v = wp.vec3(qq[0], qq[1], qq[2])
    s = wp.length(v)
    k = float(2.0)
    if s > 1.0e-6:
        k = 2.0 * wp.atan2(s, qq[3]) / s
    else:
        k = 2.0 / wp.max(qq[3], 1.0e-6)
    return v * k


@wp.func
def quat_exp(r: wp.vec3):
    """Unit quaternion of a rotation vector ``r`` [rad]."""
    a = wp.length(r)
    if a > 1.0e-8:
        return wp.quat_from_axis_angle(r / a, a)
    return wp.normalize(wp.quat(0.5 * r[0], 0.5 * r[1], 0.5 * r[2], 1.0))
