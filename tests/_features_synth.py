"""Synthetic motions for the features, metrics and render tests (no data files needed)."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from warp_physdiff.body import skeleton as sk
from warp_physdiff.body.spec import default_body
from warp_physdiff.metrics.physics import body_lowest_points
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion

J = {n: i for i, n in enumerate(sk.SMPL_JOINT_NAMES)}
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def gait(T: int = 60, fps: float = 30.0, speed: float = 1.2, turn_rate: float = 0.4, yaw0: float = 0.3,
         on_ground: bool = True, sway: float = 0.1) -> Motion:
    """A walking-like gait on a curve: legs, knees and arms swing, the pelvis follows the path.

    With ``on_ground`` the root height puts the lowest geometry point of each frame at z = 0;
    ``sway`` [rad] is the amplitude of the chest's turn (it swings the facing direction).
    """
    t = np.arange(T) / fps
    phase = 2 * np.pi * 0.9 * t
    yaw = yaw0 + turn_rate * t
    q = rot.quat_identity((T, 24))
    q[:, 0] = rot.quat_mul(rot.quat_from_axis_angle(_Z, yaw), rot.quat_from_axis_angle(_Y, 0.5 * sway * np.sin(2 * phase)))
    # hips swing about the lateral (Y) axis, opposite phases; knees bend (positive about Y)
    q[:, J["L_Hip"]] = rot.quat_from_axis_angle(_Y, -0.45 * np.sin(phase))
    q[:, J["R_Hip"]] = rot.quat_from_axis_angle(_Y, 0.45 * np.sin(phase))
    q[:, J["L_Knee"]] = rot.quat_from_axis_angle(_Y, 0.5 * (1 + np.sin(phase + 1.2)))
    q[:, J["R_Knee"]] = rot.quat_from_axis_angle(_Y, 0.5 * (1 - np.sin(phase + 1.2)))
    q[:, J["L_Shoulder"]] = rot.quat_mul(rot.quat_from_axis_angle(_X, -1.2 + 0 * t), rot.quat_from_axis_angle(_Y, 0.4 * np.sin(phase)))
    q[:, J["R_Shoulder"]] = rot.quat_mul(rot.quat_from_axis_angle(_X, 1.2 + 0 * t), rot.quat_from_axis_angle(_Y, -0.4 * np.sin(phase)))
    q[:, J["L_Elbow"]] = rot.quat_from_axis_angle(_Z, 0.3 + 0 * t)
    q[:, J["R_Elbow"]] = rot.quat_from_axis_angle(_Z, -0.3 + 0 * t)
    q[:, J["Spine2"]] = rot.quat_from_axis_angle(_Z, sway * np.sin(phase))
    heading = np.stack([np.cos(yaw), np.sin(yaw), 0 * yaw], -1)
    root = np.cumsum(heading * speed / fps, axis=0) + np.array([0.5, -0.2, 0.0])
    root[:, 2] = 1.0
    m = Motion(fps, root, q, name="gait")
    if on_ground:
        low = body_lowest_points(m.joints, m.global_quat, default_body()).min(-1)
        root[:, 2] -= low
        m = Motion(fps, root, q, name="gait")
    return m


def random_smooth(T: int = 40, fps: float = 30.0, seed: int = 0, amplitude: float = 0.6) -> Motion:
    """Random smooth joint rotations and root path (rotation vectors low-pass filtered in time)."""
    rng = np.random.default_rng(seed)
    rv = gaussian_filter1d(rng.normal(size=(T, 24, 3)), 4.0, axis=0) * amplitude * 4
    root = gaussian_filter1d(rng.normal(size=(T, 3)), 4.0, axis=0) * 2 + np.array([0.0, 0.0, 1.0])
    q = rot.quat_from_rotvec(rv)
    return Motion(fps, root, q, name="random")


def standing(T: int = 10, fps: float = 20.0, lift: float = 0.0) -> Motion:
    """The rest pose with its lowest geometry point at height ``lift`` [m], still."""
    q = rot.quat_identity((T, 24))
    low = default_body().lowest_rest_point()
    root = np.tile(np.array([0.0, 0.0, -low + lift]), (T, 1))
    return Motion(fps, root, q, name="stand")
