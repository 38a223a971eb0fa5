"""HumanML3D's 263-d motion representation (Guo et al., CVPR 2022), reimplemented and vectorised.

The representation is Y up inside (as in HumanML3D); the project is Z up, X forward. We convert
at this module's boundary with :func:`warp_physdiff.body.skeleton.zup_to_yup` (our ``(X, Y, Z)``
becomes ``(x, y, z) = (Y, Z, X)``: our +X forward is HumanML3D's +z, our +Z up its +y, our +Y
left its +x).

Layout of one feature row (``docs/humanml3d.md`` has the full table), 22 joints in SMPL order:

===========  =====  ==========================================================================
slice        size   content (frame t, canonical Y-up frame, metres per frame at 20 fps)
===========  =====  ==========================================================================
0            1      root angular velocity about y: **minus half** the heading change t -> t+1
                    [rad] (half the change of the world-to-heading rotation; left turn < 0)
1:3          2      root linear velocity (x, z) t -> t+1, in the heading frame of t+1 [m/frame]
3            1      root (pelvis) height above the lowest joint of the clip [m]
4:67         21x3   joints 1..21 relative to the root in x, z; absolute height y; heading frame
67:193       21x6   6D local rotations of joints 1..21 (first two matrix columns, Y up)
193:259      22x3   joint velocities t -> t+1 in the heading frame of t [m/frame]
259:263      4      foot contacts (L_Ankle, L_Foot, R_Ankle, R_Foot), 1.0 or 0.0
===========  =====  ==========================================================================

A clip of T frames gives T - 1 rows (the velocities need frame t + 1; the last frame is dropped).

Canonical frame (HumanML3D's ``process_file``): the lowest joint over the whole clip is put at
height 0, the root's first-frame ground position at the origin, and the first frame turned to
face +z (the facing direction is ``up x across``, ``across`` the sum of the right-minus-left hip
and shoulder vectors). The heading of each frame is that facing direction smoothed by a Gaussian
of 20 frames; the first frame's heading is defined as +z (as HumanML3D's IK does), which makes
:func:`recover_from_ric` return the canonical joints exactly.

The 6D slice holds the Motion's **true** local joint rotations (SMPL convention: joint j's row
rotates body j relative to its parent), not HumanML3D's rotations from its own IK of the joint
positions (which lose bone twist and are stored one joint down the chain). Ours are the
rotations the simulator's PD targets use, so the features of a simulated motion carry them
exactly. See ``docs/humanml3d.md``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..body import skeleton
from . import rotations as rot
from .motion import Motion, check_finite
from .ops import resample

try:
    import torch
except ImportError:  # pragma: no cover
    torch = None

__all__ = [
    "FEATURE_DIM",
    "NUM_JOINTS",
    "FEATURE_SLICES",
    "FOOT_CONTACT_JOINTS",
    "FeatureConfig",
    "Canonical",
    "joints_to_features",
    "joints_to_features_batch",
    "motion_to_features",
    "recover_root_rot_pos",
    "recover_from_ric",
    "features_to_joints",
    "canonical_windows",
    "canonical_windows_unchecked",
    "feature_rotations",
    "features_to_motion",
    "FeatureStats",
    "compute_stats",
    
    "build_corpus_features",
]

NUM_JOINTS = skeleton.HUMANML3D_NUM_JOINTS
"""HumanML3D's 22 joints: SMPL's first 22 (no hands)."""

FEATURE_DIM = 4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3 + 4
"""263 = 4 root + 21x3 positions + 21x6 rotations + 22x3 velocities + 4 contacts."""

FEATURE_SLICES: dict[str, slice] = {
    "root_rot_vel": slice(0, 1),
    "root_lin_vel": slice(1, 3),
    "root_height": slice(3, 4),
    "ric": slice(4, 4 + (NUM_JOINTS - 1) * 3),
    "rot6d": slice(4 + (NUM_JOINTS - 1) * 3, 4 + (NUM_JOINTS - 1) * 9),
    "local_vel": slice(4 + (NUM_JOINTS - 1) * 9, 4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3),
    "foot_contact": slice(4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3, FEATURE_DIM),
}
"""Named slices of a feature row (see the module docstring)."""

_J = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}
FOOT_CONTACT_JOINTS = (_J["L_Ankle"], _J["L_Foot"], _J["R_Ankle"], _J["R_Foot"])
"""SMPL indices of the four contact channels, in feature order (HumanML3D's fid_l then fid_r)."""
_FACE = (_J["R_Hip"], _J["L_Hip"], _J["R_Shoulder"], _J["L_Shoulder"])

# v_yup = _P @ v_zup  (the matrix of skeleton.zup_to_yup)
_P = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class FeatureConfig:
    """How features are made from motions.

    Attributes:
        fps: frame rate of the features [Hz] (HumanML3D: 20).
        contact_threshold: a foot joint is in contact from t to t+1 when its squared displacement
            is below this [m^2 per frame] (HumanML3D's ``feet_thre`` 0.002, i.e. 0.89 m/s at 20 fps).
        facing_sigma: std of the Gaussian smoothing the facing direction over time [frames].
    """

    fps: float = 20.0
    contact_threshold: float = 0.002
    facing_sigma: float = 20.0

    def validate(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"FeatureConfig.fps: expected a positive number, got {self.fps!r}")
        if not (np.isfinite(self.contact_threshold) and self.contact_threshold > 0):
            raise ValueError(f"FeatureConfig.contact_threshold: expected a positive number of m^2, got {self.contact_threshold!r}")
        if not (np.isfinite(self.facing_sigma) and self.facing_sigma >= 0):
            raise ValueError(f"FeatureConfig.facing_sigma: expected a number >= 0 of frames, got {self.facing_sigma!r}")


@dataclass(frozen=True)
class Canonical:
    """How a clip's world joints map to its canonical feature frame.

    ``canonical_yup = R_y(yaw) @ (zup_to_yup(world) - (origin[1], floor, origin[0]))``, with
    ``R_y`` a rotation about HumanML3D's up axis y (our Z).

    Attributes:
        floor: world height (Z) of the clip's lowest joint over all frames [m]; on a corpus
            motion (feet on the ground) this is the sole offset, the height of the lowest joint
            above the ground.
        origin: world ground position (X, Y) of the root in the first frame [m], shape (2,).
        yaw: rotation about the up axis that turned the first frame to face forward [rad].
    """

    floor: float
    origin: np.ndarray
    yaw: float

    def to_world(self, joints_yup: np.ndarray) -> np.ndarray:
        """Canonical Y-up joints (..., 3) -> world Z-up joints (..., 3) [m] (numpy)."""
        j = np.asarray(joints_yup, dtype=np.float64)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        # inverse of the rotation about y by yaw
        x = c * j[..., 0] - s * j[..., 2]
        z = s * j[..., 0] + c * j[..., 2]
        y = j[..., 1]
        back = np.stack([x, y, z], -1) + np.array([self.origin[1], self.floor, self.origin[0]])
        return skeleton.yup_to_zup(back)


def _yrot_quat(angle):
    """Quaternions (..., 4) of rotations by ``angle`` (...) [rad] about the y axis (numpy)."""
    angle = np.asarray(angle, dtype=np.float64)
    z = np.zeros_like(angle)
    return np.stack([np.cos(0.5 * angle), z, np.sin(0.5 * angle), z], -1)


def _yaw_to_face_z(forward):
    """Angle (...) about y turning horizontal directions ``forward`` (..., 3) to +z."""
    return -np.arctan2(forward[..., 0], forward[..., 2])


def _facing(positions):
    """HumanML3D's facing direction ``up x across`` of Y-up joints (..., 22, 3), normalised."""
    r_hip, l_hip, r_sh, l_sh = _FACE
    across = positions[..., r_hip, :] - positions[..., l_hip, :] + positions[..., r_sh, :] - positions[..., l_sh, :]
    across = across / np.linalg.norm(across, axis=-1, keepdims=True).clip(1e-9)
    forward = np.cross(np.array([0.0, 1.0, 0.0]), across)
    return forward


def _check_array(name: str, a: np.ndarray, shape_tail: tuple, form: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != len(shape_tail) + 1 or tuple(a.shape[1:]) != shape_tail:
        raise ValueError(f"{name}: expected shape {form}, got {a.shape}")
    check_finite(name, a)
    return a


def joints_to_features(joints, local_quat, config: FeatureConfig = FeatureConfig()) -> tuple[np.ndarray, Canonical]:
    """HumanML3D features of one clip from world joints and local rotations (Z up, our frame).

    The joints must be sampled at ``config.fps`` (the features' velocities are per frame).

    Args:
        joints: (T, 22 or 24, 3) world joint positions [m], SMPL order, Z up; T >= 2.
        local_quat: (T, 22 or 24, 4) w-x-y-z local rotations as in :class:`Motion` (row 0, the
            root's world orientation, is not used: the root enters through its heading only).
        config: frame rate and thresholds.

    Returns:
        ``(features (T-1, 263) float64, canonical)``: the rows and the clip's canonical frame.
    """
    config.validate()
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1] not in (NUM_JOINTS, skeleton.NUM_JOINTS) or joints.shape[2] != 3:
        raise ValueError(f"joints: expected shape (T, 22 or 24, 3), got {joints.shape}")
    T = joints.shape[0]
    if T < 2:
        raise ValueError(f"joints: expected at least 2 frames, got {T}")
    local_quat = np.asarray(local_quat, dtype=np.float64)
    if local_quat.ndim != 3 or local_quat.shape[0] != T or local_quat.shape[1] < NUM_JOINTS or local_quat.shape[2] != 4:
        raise ValueError(f"local_quat: expected shape ({T}, 22 or 24, 4) to match joints, got {local_quat.shape}")
    check_finite("joints", joints)
    check_finite("local_quat", local_quat)
    feats, floor, origin, yaw0 = _features_of_batch(joints[None], local_quat[None], config)
    return feats[0], Canonical(floor=float(floor[0]), origin=np.array([origin[0, 2], origin[0, 0]]), yaw=float(yaw0[0]))


def joints_to_features_batch(joints, local_quat, config: FeatureConfig = FeatureConfig()) -> np.ndarray:
    """:func:`joints_to_features` of ``n`` clips of one length at once (each clip's own floor,
    origin and first heading; the same arithmetic as clip by clip).

    Args:
        joints: (n, T, 22 or 24, 3) world joint positions [m], SMPL order, Z up; T >= 2.
        local_quat: (n, T, 22 or 24, 4) w-x-y-z local rotations as in :class:`Motion`.
        config: frame rate and thresholds.

    Returns:
        (n, T-1, 263) float64 features.
    """
    config.validate()
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 4 or joints.shape[2] not in (NUM_JOINTS, skeleton.NUM_JOINTS) or joints.shape[3] != 3:
        raise ValueError(f"joints: expected shape (n, T, 22 or 24, 3), got {joints.shape}")
    n, T = joints.shape[:2]
    if T < 2:
        raise ValueError(f"joints: expected at least 2 frames, got {T}")
    local_quat = np.asarray(local_quat, dtype=np.float64)
    if local_quat.ndim != 4 or local_quat.shape[:2] != (n, T) or local_quat.shape[2] < NUM_JOINTS or local_quat.shape[3] != 4:
        raise ValueError(f"local_quat: expected shape ({n}, {T}, 22 or 24, 4) to match joints, got {local_quat.shape}")
    for k in range(n):
        check_finite(f"joints[{k}]", joints[k])
        check_finite(f"local_quat[{k}]", local_quat[k])

    return _features_of_batch(joints, local_quat, config)[0]


def _features_of_batch(joints: np.ndarray, local_quat: np.ndarray, config: FeatureConfig):
    """The features of ``n`` checked clips of one length, (n, T, 22 or 24, 3) joints and
    (n, T, >= 22, 4) local rotations: ``(features (n, T-1, 263), floor (n,), origin (n, 3), yaw0 (n,))``."""
    n, T = joints.shape[:2]
    pos = skeleton.zup_to_yup(joints[:, :, :NUM_JOINTS]).astype(np.float64)  # (n, T, 22, 3) Y up
    # put on the floor, root's first ground position at the origin
    floor = pos[..., 1].min(axis=(1, 2))
    pos[..., 1] -= floor[:, None, None]
    origin = pos[:, 0, 0] * np.array([1.0, 0.0, 1.0])
    pos = pos - origin[:, None, None]
    # first frame faces +z
    fwd0 = _facing(pos[:, 0])
    yaw0 = _yaw_to_face_z(fwd0 / np.linalg.norm(fwd0, axis=-1, keepdims=True).clip(1e-9))
    q0 = _yrot_quat(yaw0)
    pos = rot.quat_rotate(q0[:, None, None], pos)
    global_pos = pos.copy()

    # foot contacts t -> t+1
    fid = list(FOOT_CONTACT_JOINTS)
    disp2 = ((global_pos[:, 1:, fid] - global_pos[:, :-1, fid]) ** 2).sum(-1)  # (n, T-1, 4)
    contacts = (disp2 < config.contact_threshold).astype(np.float64)

    # heading per frame: the smoothed facing direction; first frame defined as +z
    forward = _facing(global_pos)
    if config.facing_sigma > 0:
        forward = gaussian_filter1d(forward, config.facing_sigma, axis=1, mode="nearest")
    forward = forward / np.linalg.norm(forward, axis=-1, keepdims=True).clip(1e-9)
    yaw = _yaw_to_face_z(forward)
    yaw[:, 0] = 0.0
    r_rot = _yrot_quat(yaw)  # (n, T, 4): world -> heading frame

    # root velocities
    velocity = rot.quat_rotate(r_rot[:, 1:], global_pos[:, 1:, 0] - global_pos[:, :-1, 0])  # (n, T-1, 3)
    # w >= 0 first: HumanML3D's code takes arcsin(q_y) as it comes, which flips the sign of the
    # turn on a frame where the heading crosses +-180 degrees (w < 0 there)
    r_velocity = rot.quat_canonical(rot.quat_mul(r_rot[:, 1:], rot.quat_conj(r_rot[:, :-1])))
    r_velocity = np.arcsin(np.clip(r_velocity[..., 2:3], -1.0, 1.0))

    # rotation-invariant positions: x, z relative to the root, in the heading frame
    ric = global_pos.copy()
    ric[..., 0] -= ric[:, :, 0:1, 0]
    ric[..., 2] -= ric[:, :, 0:1, 2]
    ric = rot.quat_rotate(r_rot[:, :, None, :], ric)
    root_y = ric[:, :, 0, 1:2]

    # joint velocities in the heading frame of t
    local_vel = rot.quat_rotate(r_rot[:, :-1, None, :], global_pos[:, 1:] - global_pos[:, :-1])

    # 6D local rotations of joints 1..21, expressed in the Y-up frame: R_yup = P R P^T
    R = rot.quat_to_matrix(rot.quat_normalize(local_quat[:, :, 1:NUM_JOINTS]))
    R_yup = _P @ R @ _P.T
    rot6d = rot.matrix_to_6d(R_yup).reshape(n, T, -1)
    feats = np.concatenate([r_velocity, velocity[..., [0, 2]], root_y[:, :-1], ric[:, :-1, 1:].reshape(n, T - 1, -1),
                            rot6d[:, :-1], local_vel.reshape(n, T - 1, -1), contacts], axis=-1)
    return feats, floor, origin, yaw0


def motion_to_features(motion: Motion, config: FeatureConfig = FeatureConfig()) -> tuple[np.ndarray, Canonical]:
    """Features (T20 - 1, 263) of a :class:`Motion`, resampled to ``config.fps`` first."""
    m = resample(motion, config.fps)
    if m.num_frames < 2:
        raise ValueError(f"motion: expected at least 2 frames at {config.fps} fps, got {m.num_frames}")
    return joints_to_features(m.joints, m.joint_quat, config)


# ----------------------------------------------------------------------------- recovery (torch)
def _as_torch(x):
    if torch is None:  # pragma: no cover
        raise ImportError("torch is required for feature recovery")
    if isinstance(x, torch.Tensor):
        return x, True
    return torch.as_tensor(np.asarray(x, dtype=np.float64)), False


def _check_features(name: str, data) -> None:
    if data.shape[-1] != FEATURE_DIM or data.ndim < 2:
        raise ValueError(f"{name}: expected shape (..., T, {FEATURE_DIM}), got {tuple(data.shape)}")
    bad = ~torch.isfinite(data.detach()).all(-1)
    if bool(bad.any()):
        frame = int(torch.nonzero(bad.reshape(-1, bad.shape[-1]).any(0))[0])
        raise ValueError(f"{name}: non-finite value (NaN or inf) at frame {frame}")


def recover_root_rot_pos(data):
    """Root heading quaternions and root positions from features (HumanML3D's definition).

    Args:
        data: (..., T, 263) features (torch or numpy, not normalised).

    Returns:
        ``(r_rot_quat (..., T, 4), r_pos (..., T, 3))``, canonical Y-up frame; ``r_rot_quat``
        turns the world into each frame's heading frame (w-x-y-z), ``r_pos`` in metres.
    """
    data, was_torch = _as_torch(data)
    _check_features("data", data)
    r_rot_quat, r_pos = _root_rot_pos(data)
    if was_torch:
        return r_rot_quat, r_pos
    return r_rot_quat.numpy(), r_pos.numpy()


def _root_rot_pos(data):
    rot_vel = data[..., 0]
    ang = torch.cumsum(torch.nn.functional.pad(rot_vel[..., :-1], (1, 0)), dim=-1)
    zeros = torch.zeros_like(ang)
    # HumanML3D stores half the heading change, so (cos a, 0, sin a, 0) is a rotation by 2a
    r_rot_quat = torch.stack([torch.cos(ang), zeros, torch.sin(ang), zeros], -1)
    step = torch.zeros(data.shape[:-1] + (3,), dtype=data.dtype, device=data.device)
    step[..., 1:, 0] = data[..., :-1, 1]
    step[..., 1:, 2] = data[..., :-1, 2]
    step = rot.quat_rotate(rot.quat_conj(r_rot_quat), step)
    r_pos = torch.cumsum(step, dim=-2)
    return r_rot_quat, torch.cat([r_pos[..., 0:1], data[..., 3:4], r_pos[..., 2:3]], -1)


def recover_from_ric(data, joints_num: int = NUM_JOINTS):
    """Joint positions from the features' root and rotation-invariant positions (HumanML3D).

    Args:
        data: (..., T, 263) features (torch or numpy, not normalised); batched on any leading axes.
        joints_num: 22.

    Returns:
        (..., T, 22, 3) joint positions in the canonical **Y-up** frame [m] (lowest joint of the
        source clip at height 0), torch or numpy like ``data``; differentiable in torch.
    """
    if joints_num != NUM_JOINTS:
        raise ValueError(f"joints_num: expected {NUM_JOINTS}, got {joints_num}")
    data, was_torch = _as_torch(data)
    _check_features("data", data)
    r_rot_quat, r_pos = _root_rot_pos(data)
    ric = data[..., FEATURE_SLICES["ric"]].reshape(data.shape[:-1] + (joints_num - 1, 3))
    inv = rot.quat_conj(r_rot_quat)[..., None, :].expand(ric.shape[:-1] + (4,))
    ric = rot.quat_rotate(inv, ric)
    ric = ric + torch.stack([r_pos[..., 0], torch.zeros_like(r_pos[..., 0]), r_pos[..., 2]], -1)[..., None, :]
    out = torch.cat([r_pos[..., None, :], ric], dim=-2)
    return out if was_torch else out.numpy()


def _gaussian_smooth_nearest(x, sigma: float, last):
    """scipy's ``gaussian_filter1d(x, sigma, axis=1, mode="nearest")`` (truncate 4) of each
    sequence of a torch batch ``x`` (B, L, C) whose valid frames are ``0..last[b]``; frames past
    ``last`` are treated as absent (the edge value repeats there, as scipy pads)."""
    B, L, C = x.shape
    radius = int(4.0 * float(sigma) + 0.5)
    taps = torch.arange(-radius, radius + 1, device=x.device, dtype=x.dtype)
    w = torch.exp(-0.5 * (taps / float(sigma)) ** 2)
    w = w / w.sum()
    u = torch.arange(-radius, L + radius, device=x.device)
    idx = torch.minimum(u.clamp_min(0)[None, :], last[:, None])  # (B, L + 2r)
    padded = torch.gather(x, 1, idx[..., None].expand(B, idx.shape[1], C))  # (B, L + 2r, C)
    out = torch.nn.functional.conv1d(padded.transpose(1, 2).reshape(B * C, 1, -1), w.flip(0)[None, None])
    return out.reshape(B, C, L).transpose(1, 2)


def _facing_torch(positions):
    """:func:`_facing` of torch Y-up joints (..., 22, 3)."""
    r_hip, l_hip, r_sh, l_sh = _FACE
    across = positions[..., r_hip, :] - positions[..., l_hip, :] + positions[..., r_sh, :] - positions[..., l_sh, :]
    across = across / torch.linalg.norm(across, dim=-1, keepdim=True).clamp_min(1e-9)
    # up x across with up = +y: (across_z, 0, -across_x)
    return torch.stack([across[..., 2], torch.zeros_like(across[..., 0]), -across[..., 0]], -1)


def _yrot_quat_torch(angle):
    z = torch.zeros_like(angle)
    return torch.stack([torch.cos(0.5 * angle), z, torch.sin(0.5 * angle), z], -1)


def canonical_windows(data, lengths, config: FeatureConfig = FeatureConfig()):
    """Features of windows cut from clips' feature rows, as :func:`joints_to_features` makes them
    from each window's own joints (torch, batched, on the data's device).

    A window of rows ``s..s+n-1`` cut from a clip's features is not the features of that stretch
    of motion: those put the window's own lowest joint at height 0, turn its first frame to face
    +z by its *own* hips and shoulders (so its first yaw-rate row is the turn from that facing to
    the smoothed heading), and smooth the heading with the window's ends as edges. This recovers
    the window's n + 1 frames (frames 0..n-1 from :func:`recover_from_ric`, frame n from the last
    row's joint velocities) and recomputes every row from them; the 6D rotations (local, so
    unchanged) and the foot contacts (displacements, so unchanged) are taken as given.

    Args:
        data: (B, L, 263) raw (not normalised) feature rows, each window from row 0; rows at or
            past ``lengths[b]`` are ignored (any finite values).
        lengths: (B,) int number of rows of each window, 1..L.
        config: the corpus's feature settings (``facing_sigma``).

    Returns:
        (B, L, 263) the windows' own features, canonical Y-up frame (rows past each length are
        zero), the dtype of ``data``.
    """
    if torch is None:  # pragma: no cover
        raise ImportError("torch is required for canonical_windows")
    if not isinstance(data, torch.Tensor) or data.ndim != 3 or data.shape[-1] != FEATURE_DIM:
        raise ValueError(f"data: expected a torch tensor of shape (B, L, {FEATURE_DIM}), got "
                         f"{tuple(getattr(data, 'shape', ()))}")
    B, L, _ = data.shape
    lengths = torch.as_tensor(lengths, device=data.device).long()
    if lengths.shape != (B,) or bool((lengths < 1).any()) or bool((lengths > L).any()):
        raise ValueError(f"lengths: expected ({B},) integers in 1..{L}, got {lengths.tolist()}")
    _check_features("data", data)
    return canonical_windows_unchecked(data, lengths, config.facing_sigma)


def canonical_windows_unchecked(data, lengths, facing_sigma: float):
    """:func:`canonical_windows` without its input checks (which wait for the device): for a
    training loop whose windows are valid by construction. ``lengths`` (B,) int64 on the data's
    device."""
    B, L, _ = data.shape
    ar = torch.arange(L, device=data.device)
    valid = ar[None, :] < lengths[:, None]  # (B, L)
    r_rot, _ = _root_rot_pos(data)
    joints = recover_from_ric(data)  # (B, L, 22, 3)
    b = torch.arange(B, device=data.device)
    last = lengths - 1
    vel = data[b, last, FEATURE_SLICES["local_vel"]].reshape(B, NUM_JOINTS, 3)
    nxt = joints[b, last] + rot.quat_rotate(rot.quat_conj(r_rot[b, last])[:, None, :].expand(B, NUM_JOINTS, 4), vel)
    pos = torch.cat([joints, torch.zeros_like(joints[:, :1])], 1)
    pos[b, lengths] = nxt
    # frames 0..n of each window; past n, frame n repeated (no effect on the floor or the edge padding)
    frame_idx = torch.minimum(torch.arange(L + 1, device=data.device)[None, :], lengths[:, None])
    pos = torch.gather(pos, 1, frame_idx[..., None, None].expand(B, L + 1, NUM_JOINTS, 3))

    floor = pos[..., 1].amin(dim=(1, 2))
    pos = pos - torch.stack([pos[:, 0, 0, 0], floor, pos[:, 0, 0, 2]], -1)[:, None, None, :]
    fwd0 = _facing_torch(pos[:, 0])
    q0 = _yrot_quat_torch(-torch.atan2(fwd0[..., 0], fwd0[..., 2]))
    pos = rot.quat_rotate(q0[:, None, None, :].expand(pos.shape[:-1] + (4,)), pos)

    forward = _facing_torch(pos)
    if facing_sigma > 0:
        forward = _gaussian_smooth_nearest(forward, facing_sigma, lengths)
    forward = forward / torch.linalg.norm(forward, dim=-1, keepdim=True).clamp_min(1e-9)
    yaw = -torch.atan2(forward[..., 0], forward[..., 2])
    yaw = torch.cat([torch.zeros_like(yaw[:, :1]), yaw[:, 1:]], 1)
    heading = _yrot_quat_torch(yaw)  # (B, L + 1, 4)

    root = pos[:, :, 0]
    velocity = rot.quat_rotate(heading[:, 1:], root[:, 1:] - root[:, :-1])
    turn = rot.quat_canonical(rot.quat_mul(heading[:, 1:], rot.quat_conj(heading[:, :-1])))
    r_velocity = torch.asin(turn[..., 2:3].clamp(-1.0, 1.0))
    ric = pos - torch.stack([root[..., 0], torch.zeros_like(root[..., 0]), root[..., 2]], -1)[:, :, None, :]
    ric = rot.quat_rotate(heading[:, :, None, :].expand(ric.shape[:-1] + (4,)), ric)
    local_vel = rot.quat_rotate(heading[:, :-1, None, :].expand(B, L, NUM_JOINTS, 4), pos[:, 1:] - pos[:, :-1])
    out = torch.cat([r_velocity, velocity[..., [0, 2]], ric[:, :L, 0, 1:2], ric[:, :L, 1:].reshape(B, L, -1),
                     data[..., FEATURE_SLICES["rot6d"]], local_vel.reshape(B, L, -1),
                     data[..., FEATURE_SLICES["foot_contact"]]], -1)
    return out * valid[..., None].to(out.dtype)


def features_to_joints(data, sole_offset: float = 0.0):
    """World joints in **our Z-up frame** from features: :func:`recover_from_ric`, then Y up ->
    Z up, lifted by ``sole_offset`` [m] (the height of the lowest joint above the ground, from the
    corpus's ``meta.json``) so that the feet stand on the ground z = 0.

    Args:
        data: (..., T, 263) features (torch or numpy, not normalised).
        sole_offset: metres added to every height.

    Returns:
        (..., T, 22, 3) [m], SMPL order, torch or numpy like ``data``.
    """
    if not np.isfinite(sole_offset):
        raise ValueError(f"sole_offset: expected a finite number of metres, got {sole_offset!r}")
    j = recover_from_ric(data)
    # yup_to_zup, (x, y, z) -> (z, x, y), written out so that torch autograd passes through
    xp = torch if (torch is not None and isinstance(j, torch.Tensor)) else np
    return xp.stack([j[..., 2], j[..., 0], j[..., 1] + sole_offset], -1)


def _kabsch(a, b):
    """Rotations (T, 3, 3) with ``R @ a_k ~ b_k``: a (K, 3) body-frame vectors, b (T, K, 3)."""
    H = np.einsum("ki,tkj->tij", a, b)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.swapaxes(Vt, -1, -2) @ D @ np.swapaxes(U, -1, -2)


def feature_rotations(data) -> np.ndarray:
    """The local joint rotations a clip's features carry in their 6D slice, in our Z-up frame.

    Args:
        data: (T, 263) features (numpy or torch, not normalised).

    Returns:
        (T, 22, 4) float64 w-x-y-z local rotations in SMPL order (row 0, the root, is the
        identity: the features hold only its heading), sign-continuous in time.
    """
    if torch is not None and isinstance(data, torch.Tensor):
        data = data.detach().cpu().double().numpy()
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != FEATURE_DIM:
        raise ValueError(f"data: expected shape (T, {FEATURE_DIM}) for one clip, got {data.shape}")
    check_finite("data", data)
    T = data.shape[0]
    quat = rot.quat_identity((T, NUM_JOINTS))
    R_yup = rot.sixd_to_matrix(data[:, FEATURE_SLICES["rot6d"]].reshape(T, NUM_JOINTS - 1, 6))
    quat[:, 1:] = rot.matrix_to_quat(_P.T @ R_yup @ _P)
    return rot.quat_continuous(quat)


def features_to_motion(data, fps: float = 20.0, sole_offset: float = 0.0,
                       offsets: np.ndarray = skeleton.REST_OFFSETS) -> Motion:
    """A :class:`Motion` (canonical frame, Z up) from one clip's features, without IK.

    The root position is the recovered pelvis (lifted by ``sole_offset`` [m]); the pelvis's world
    orientation is the rotation that best maps its rest offsets to L_Hip, R_Hip and Spine1
    (Kabsch); joints 1..21 take the 6D slice's local rotations; the hands (22, 23) the identity.
    For features made from a Motion on the same ``offsets`` this reproduces its joints; for
    generated features (whose rotations and positions need not agree) it is a starting point for
    inverse kinematics, not a substitute.

    Args:
        data: (T, 263) features (numpy or torch, not normalised).
        fps: their frame rate [Hz].
        sole_offset: height added to every joint [m] (``meta.json``'s ``sole_offset``).
        offsets: (24, 3) rest offsets of the skeleton [m].

    Returns:
        a Motion of T frames at ``fps``.
    """
    if torch is not None and isinstance(data, torch.Tensor):
        data = data.detach().cpu().double().numpy()
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != FEATURE_DIM:
        raise ValueError(f"data: expected shape (T, {FEATURE_DIM}) for one clip, got {data.shape}")
    joints = features_to_joints(data, sole_offset)  # (T, 22, 3) Z up
    T = data.shape[0]
    kids = [_J["L_Hip"], _J["R_Hip"], _J["Spine1"]]
    offsets = np.asarray(offsets, dtype=np.float64)
    R_root = _kabsch(offsets[kids], joints[:, kids] - joints[:, :1])
    quat = rot.quat_identity((T, skeleton.NUM_JOINTS))
    quat[:, 0] = rot.matrix_to_quat(R_root)
    R_yup = rot.sixd_to_matrix(data[:, FEATURE_SLICES["rot6d"]].reshape(T, NUM_JOINTS - 1, 6))
    quat[:, 1:NUM_JOINTS] = rot.matrix_to_quat(_P.T @ R_yup @ _P)
    return Motion(fps, joints[:, 0], rot.quat_continuous(quat), offsets)


# ----------------------------------------------------------------------------- normalisation
@dataclass
class FeatureStats:
    """Mean and std for feature normalisation ``(x - mean) / std``.

    Attributes:
        mean: (263,) per-dimension mean.
        std: (263,) per-dimension std, averaged within each group as HumanML3D does.
    """

    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self) -> None:
        self.mean = np.asarray(self.mean, dtype=np.float64)
        self.std = np.asarray(self.std, dtype=np.float64)
        for name, a in (("mean", self.mean), ("std", self.std)):
            if a.shape != (FEATURE_DIM,):
                raise ValueError(f"FeatureStats.{name}: expected shape ({FEATURE_DIM},), got {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"FeatureStats.{name}: non-finite value at index {int(np.argmax(~np.isfinite(a)))}")
        if np.any(self.std <= 0):
            raise ValueError(f"FeatureStats.std: expected positive values, index {int(np.argmax(self.std <= 0))} is not")

    def _cast(self, x):
        if torch is not None and isinstance(x, torch.Tensor):
            return (torch.as_tensor(self.mean, dtype=x.dtype, device=x.device),
                    torch.as_tensor(self.std, dtype=x.dtype, device=x.device))
        return self.mean.astype(np.asarray(x).dtype), self.std.astype(np.asarray(x).dtype)

    def normalize(self, x):
        """(..., 263) features -> normalised, numpy or torch like ``x``."""
        if x.shape[-1] != FEATURE_DIM:
            raise ValueError(f"x: expected shape (..., {FEATURE_DIM}), got {tuple(x.shape)}")
        m, s = self._cast(x)
        return (x - m) / s

    def denormalize(self, x):
        """Inverse of :meth:`normalize`."""
        if x.shape[-1] != FEATURE_DIM:
            raise ValueError(f"x: expected shape (..., {FEATURE_DIM}), got {tuple(x.shape)}")
        m, s = self._cast(x)
        return x * s + m

    def save(self, folder: str | os.PathLike) -> None:
        """Write ``mean.npy`` and ``std.npy`` (float32) into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / "mean.npy", self.mean.astype(np.float32))
        np.save(folder / "std.npy", self.std.astype(np.float32))

    @classmethod
    def load(cls, folder: str | os.PathLike) -> "FeatureStats":
        """Read ``mean.npy`` and ``std.npy`` from ``folder``."""
        folder = Path(folder)
        for f in ("mean.npy", "std.npy"):
            if not (folder / f).is_file():
                raise FileNotFoundError(f"folder: no {f} in {str(folder)!r}")
        return cls(np.load(folder / "mean.npy"), np.load(folder / "std.npy"))


def compute_stats(features: list[np.ndarray], eps: float = 1e-6) -> FeatureStats:
    """Mean and group-averaged std over all rows of ``features`` (list of (T_i, 263)).

    As in HumanML3D, the std is averaged within each group (root rotation velocity, root linear
    velocity, root height, positions, rotations, velocities, contacts), so the relative scale of
    dimensions inside a group is kept; ``eps`` floors it (a corpus without contact changes).
    """
    if not features:
        raise ValueError("features: expected at least one (T, 263) array, got none")
    for i, f in enumerate(features):
        if np.ndim(f) != 2 or np.shape(f)[1] != FEATURE_DIM:
            raise ValueError(f"features[{i}]: expected shape (T, {FEATURE_DIM}), got {np.shape(f)}")
        check_finite(f"features[{i}]", f)
    data = np.concatenate([np.asarray(f, dtype=np.float64) for f in features], 0)
    mean = data.mean(0)
    std = data.std(0)
    for sl in FEATURE_SLICES.values():
        std[sl] = std[sl].mean()
    return FeatureStats(mean, np.maximum(std, eps))


# ----------------------------------------------------------------------------- corpus
def build_corpus_features(corpus_dir: str | os.PathLike, config: FeatureConfig = FeatureConfig(),
                          progress: bool = True) -> dict:
    """Write ``features/<id>.npy``, ``mean.npy``, ``std.npy`` and ``meta.json`` for a corpus.

    Reads ``index.json`` and ``motions/<id>.npz`` (see ``docs/humanml3d.md`` for the folder
    layout), makes float32 (T20 - 1, 263) features at ``config.fps``, and the statistics from the
    ``train`` split. ``meta.json`` holds ``fps``, ``dim``, ``sole_offset`` (the median over the
    train clips of the clip's lowest-joint height [m]: add it to :func:`features_to_joints`'
    heights to stand the feet on the ground), the per-clip ``floor`` heights, the config and the
    list of clips too short for features (skipped). Feature files of clips that are no longer
    in ``index.json`` are removed.

    Returns the meta dictionary.
    """
    from tqdm import tqdm

    root = Path(corpus_dir)
    index_path = root / "index.json"
    if not index_path.is_file():
        raise FileNotFoundError(f"corpus_dir: no index.json in {str(root)!r}; expected a folder "
                                "written by `warp-physdiff prepare-data`")
    index = json.loads(index_path.read_text())
    clips = index.get("clips")
    if not isinstance(clips, list):
        raise ValueError(f"{index_path}: expected a 'clips' list")
    out = root / "features"
    out.mkdir(exist_ok=True)
    floors: dict[str, float] = {}
    train: list[np.ndarray] = []
    skipped: list[str] = []
    for clip in tqdm(clips, desc="features", disable=not progress):
        for key in ("id", "motion", "split"):
            if key not in clip:
                raise ValueError(f"{index_path}: clip {clip.get('id', '?')!r} lacks {key!r}")
        motion = Motion.load(root / clip["motion"])
        m20 = resample(motion, config.fps)
        if m20.num_frames < 2:
            skipped.append(clip["id"])
            continue
        feats, canon = joints_to_features(m20.joints, m20.joint_quat, config)
        feats = feats.astype(np.float32)
        np.save(out / f"{clip['id']}.npy", feats)
        floors[clip["id"]] = canon.floor
        if clip["split"] == "train":
            train.append(feats)
    if not train:
        raise ValueError(f"{index_path}: no clip of the train split has features; cannot compute mean/std")
    # features of clips no longer in the index (a rebuilt corpus) go away
    for stale in out.glob("*.npy"):
        if stale.stem not in floors and stale.name not in ("mean.npy", "std.npy"):
            stale.unlink()
    stats = compute_stats(train)
    stats.save(out)
    train_ids = [c["id"] for c in clips if c["split"] == "train" and c["id"] in floors]
    meta = {
        "fps": config.fps,
        "dim": FEATURE_DIM,
        "sole_offset": float(np.median([floors[i] for i in train_ids])),
        "floor": floors,
        "contact_threshold": config.contact_threshold,
        "facing_sigma": config.facing_sigma,
        "frame": "Y up inside the features; see docs/humanml3d.md",
        "skipped": skipped,
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=1))
    return meta
