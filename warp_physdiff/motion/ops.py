"""Operations on :class:`~warp_physdiff.motion.motion.Motion`: resampling, mirroring, looping, placing.

All functions return new motions and leave their input unchanged.  Frames: Z up, X forward,
Y left, metres (see :mod:`warp_physdiff.body.skeleton`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..body import skeleton
from . import rotations as rot
from .motion import Motion

__all__ = [
    "resample_times",
    "resample",
    "resample_batch",
    "mirror",
    "loop_to_duration",
    "normalize_heading",
    "place_on_ground",
]

_EPS = 1e-9
_CHUNK_FRAMES = 1024
"""source frames (motions x length) that :func:`resample_batch` resamples together"""


def resample_times(times, root_pos, joint_quat, new_times):
    """Interpolate a pose track given at (possibly uneven) ``times`` at ``new_times``.

    Args:
        times: (T,) increasing sample times [s].
        root_pos: (T, 3) positions [m], interpolated linearly.
        joint_quat: (T, J, 4) w-x-y-z, interpolated by slerp (shorter arc).
        new_times: (N,) query times [s] inside ``[times[0], times[-1]]`` (clamped otherwise).

    Returns:
        ``(root_pos (N, 3), joint_quat (N, J, 4))``.  A query time equal to a sample time (within
        1e-9 s) reproduces that sample exactly.
    """
    times = np.asarray(times, dtype=np.float64)
    new_times = np.asarray(new_times, dtype=np.float64)
    root_pos = np.asarray(root_pos, dtype=np.float64)
    joint_quat = np.asarray(joint_quat, dtype=np.float64)
    if times.ndim != 1 or times.shape[0] != root_pos.shape[0] or times.shape[0] != joint_quat.shape[0]:
        raise ValueError(f"times: expected shape (T,) matching root_pos {root_pos.shape} and joint_quat "
                         f"{joint_quat.shape}, got {times.shape}")
    if times.shape[0] > 1 and np.any(np.diff(times) <= 0):
        bad = int(np.argmax(np.diff(times) <= 0)) + 1
        raise ValueError(f"times: expected strictly increasing sample times, frame {bad} is not")
    return _resample_time_first(times, root_pos, joint_quat, new_times)


def _resample_time_first(times, root_pos, joint_quat, new_times):
    """:func:`resample_times` (checked inputs) of tracks with any batch axes after time:
    ``root_pos`` (T, ..., 3), ``joint_quat`` (T, ..., J, 4); the same arithmetic for each."""
    T = times.shape[0]
    if T == 1:
        n = new_times.shape[0]
        return np.repeat(root_pos, n, 0), np.repeat(joint_quat, n, 0)
    q = rot.quat_continuous(joint_quat)
    t = np.clip(new_times, times[0], times[-1])
    i = np.searchsorted(times, t + _EPS, side="right") - 1
    i = np.clip(i, 0, T - 2)
    span = times[i + 1] - times[i]
    frac = (t - times[i]) / span
    exact0 = np.abs(t - times[i]) <= _EPS
    exact1 = np.abs(t - times[i + 1]) <= _EPS
    frac = np.where(exact0, 0.0, np.where(exact1, 1.0, frac))
    fp = frac.reshape((-1,) + (1,) * (root_pos.ndim - 1))
    fq = frac.reshape((-1,) + (1,) * (q.ndim - 2))
    pos = root_pos[i] * (1.0 - fp) + root_pos[i + 1] * fp
    quat = rot.quat_slerp(q[i], q[i + 1], np.broadcast_to(fq, q[i].shape[:-1]))
    # samples that fall on a source instant are copied, not recomputed
    pos[exact0] = root_pos[i[exact0]]
    quat[exact0] = joint_quat[i[exact0]]
    pos[exact1] = root_pos[i[exact1] + 1]
    quat[exact1] = joint_quat[i[exact1] + 1]
    return pos, quat


def resample(motion: Motion, fps: float, num_frames: int | None = None) -> Motion:
    """The motion at ``fps`` frames per second (slerp for rotations, linear for the root).

    The new frames sit at ``k / fps`` for ``k = 0 .. floor(duration * fps)`` (or ``k = 0 ..
    num_frames - 1`` when given; instants past the end hold the last frame); frames that fall on
    an instant of the original (e.g. every third 30 fps frame is every second 20 fps frame) are
    copied exactly, so 30 -> 20 -> 30 fps reproduces the shared instants exactly.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive number, got {fps!r}")
    n = int(np.floor(motion.duration * fps + 1e-6)) + 1 if num_frames is None else int(num_frames)
    if n < 1:
        raise ValueError(f"num_frames: expected at least 1, got {n}")
    # times in units of source frames, computed as k * fps_src / fps to keep shared instants exact
    src_idx = np.arange(n, dtype=np.float64) * (motion.fps / fps)
    idx = np.arange(motion.num_frames, dtype=np.float64)
    pos, quat = resample_times(idx, motion.root_pos, motion.joint_quat, src_idx)
    return Motion(float(fps), pos, quat, motion.offsets, motion.name, dict(motion.meta))


def resample_batch(motions: Sequence[Motion], fps: float | Sequence[float],
                   num_frames: int | None | Sequence[int | None] = None) -> list[Motion]:
    """:func:`resample` of every motion (``fps`` and ``num_frames`` one for all or one per
    motion), the motions of one length, rate and output length computed together: the values
    are those of :func:`resample` motion by motion."""
    motions = list(motions)
    n = len(motions)
    fps_l = list(fps) if isinstance(fps, Sequence) else [fps] * n
    nf_l = list(num_frames) if isinstance(num_frames, Sequence) else [num_frames] * n
    if len(fps_l) != n or len(nf_l) != n:
        raise ValueError(f"fps, num_frames: expected one value or {n} (one per motion), got {len(fps_l)} and {len(nf_l)}")
    groups: dict[tuple, list[int]] = {}
    for k, (m, f, nf) in enumerate(zip(motions, fps_l, nf_l)):
        if not isinstance(m, Motion):
            raise ValueError(f"motions[{k}]: expected a Motion, got {type(m).__name__}")
        if not (np.isfinite(f) and f > 0):
            raise ValueError(f"fps[{k}]: expected a positive number, got {f!r}")
        out_n = int(np.floor(m.duration * f + 1e-6)) + 1 if nf is None else int(nf)
        if out_n < 1:
            raise ValueError(f"num_frames[{k}]: expected at least 1, got {out_n}")
        groups.setdefault((float(m.fps), m.num_frames, float(f), out_n), []).append(k)
    out: list[Motion | None] = [None] * n
    # in chunks of about _CHUNK_FRAMES frames: arrays that stay in the CPU's caches
    chunks = [(key, idx[a:a + max(1, _CHUNK_FRAMES // key[1])]) for key, idx in groups.items()
              for a in range(0, len(idx), max(1, _CHUNK_FRAMES // key[1]))]
    for (src_fps, T, f, out_n), idx in chunks:
        src_idx = np.arange(out_n, dtype=np.float64) * (src_fps / f)
        pos, quat = _resample_time_first(np.arange(T, dtype=np.float64),
                                         np.stack([motions[k].root_pos for k in idx], 1),
                                         np.stack([motions[k].joint_quat for k in idx], 1), src_idx)
        for j, k in enumerate(idx):
            m = motions[k]
            out[k] = Motion(f, pos[:, j], quat[:, j], m.offsets, m.name, dict(m.meta))
    return out


def _mirror_quat(q):
    """Reflect rotations (..., 4) in the plane Y = 0: M R M with M = diag(1, -1, 1)."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 1] = -out[..., 1]
    out[..., 3] = -out[..., 3]
    return out


def mirror(motion: Motion) -> Motion:
    """Left/right mirror image: reflect in the sagittal plane Y = 0 and swap left/right joints.

    On a left/right symmetric skeleton (the default) the mirrored motion's joints are exactly the
    reflected joints of the original with left and right swapped, and mirroring twice gives back
    the original.  The offsets are mirrored too (unchanged for a symmetric skeleton).
    """
    m = skeleton.MIRROR_SMPL
    root = skeleton.mirror_vectors(motion.root_pos)
    quat = _mirror_quat(motion.joint_quat[:, m])
    offsets = skeleton.mirror_vectors(motion.offsets[m])
    return Motion(motion.fps, root, quat, offsets, motion.name, dict(motion.meta))


def _yaw_quat(angle):
    angle = np.asarray(angle, dtype=np.float64)
    z = np.zeros_like(angle)
    return np.stack([np.cos(0.5 * angle), z, z, np.sin(0.5 * angle)], -1)


def loop_to_duration(motion: Motion, duration: float) -> Motion:
    """Repeat a cyclic (``"Loop": "wrap"``) motion until it lasts at least ``duration`` seconds.

    The last frame is taken to be the first pose again, moved: each new cycle starts where the
    previous one ended, turned about Z by the heading change over one cycle and shifted by its
    horizontal root displacement (the height is kept).  The shared frame is not repeated.
    """
    if not (np.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration: expected a non-negative number of seconds, got {duration!r}")
    T = motion.num_frames
    if T < 2:
        raise ValueError("motion: expected at least 2 frames to loop, got 1")
    if motion.duration >= duration:
        return Motion(motion.fps, motion.root_pos, motion.joint_quat, motion.offsets, motion.name,
                      dict(motion.meta))
    q_root = motion.joint_quat[:, 0]
    dyaw = float(rot.quat_yaw(q_root[-1]) - rot.quat_yaw(q_root[0]))
    step = _yaw_quat(dyaw)
    pos_list = [motion.root_pos]
    quat_list = [motion.joint_quat]
    cur_rot = np.array([1.0, 0.0, 0.0, 0.0])
    cur_end = motion.root_pos[-1].copy()
    base0 = motion.root_pos[0]
    frames = T
    while (frames - 1) / motion.fps < duration:
        cur_rot = rot.quat_mul(step, cur_rot)
        rel = motion.root_pos[1:] - base0
        rel_h = rot.quat_rotate(cur_rot, np.concatenate([rel[:, :2], np.zeros((T - 1, 1))], -1))
        pos = np.concatenate([cur_end[None, :2] + rel_h[:, :2], motion.root_pos[1:, 2:3]], -1)
        quat = motion.joint_quat[1:].copy()
        quat[:, 0] = rot.quat_mul(cur_rot, quat[:, 0])
        pos_list.append(pos)
        quat_list.append(quat)
        cur_end = pos[-1].copy()
        frames += T - 1
    return Motion(motion.fps, np.concatenate(pos_list), np.concatenate(quat_list), motion.offsets,
                  motion.name, dict(motion.meta))


def normalize_heading(motion: Motion) -> Motion:
    """Turn about Z and shift so that frame 0 has its pelvis above the origin facing +X.

    The height is unchanged.  Returns a new motion.
    """
    yaw0 = float(rot.quat_yaw(motion.joint_quat[0, 0]))
    r = _yaw_quat(-yaw0)
    root = motion.root_pos.copy()
    root[:, :2] -= root[0, :2]
    root = rot.quat_rotate(np.broadcast_to(r, root.shape[:-1] + (4,)), root)
    quat = motion.joint_quat.copy()
    quat[:, 0] = rot.quat_mul(r, quat[:, 0])
    return Motion(motion.fps, root, quat, motion.offsets, motion.name, dict(motion.meta))


def place_on_ground(motion: Motion, lowest_height: float = 0.0, percentile: float = 2.0,
                    clearance=None) -> Motion:
    """Shift the motion vertically so that its low point touches ``lowest_height`` [m].

    The low point of a frame is ``min_j (z_j - clearance_j)`` over the joints; the motion's low
    point is the ``percentile``-th percentile of that over frames (robust to a few outlier frames).

    Args:
        clearance: (24,) distance from each joint down to the body surface below it in the rest
            pose [m] (the sole height for the feet); default zeros.
    """
    if not (0.0 <= percentile <= 100.0):
        raise ValueError(f"percentile: expected a number in [0, 100], got {percentile!r}")
    c = np.zeros(skeleton.NUM_JOINTS) if clearance is None else np.asarray(clearance, dtype=np.float64)
    if c.shape != (skeleton.NUM_JOINTS,):
        raise ValueError(f"clearance: expected shape ({skeleton.NUM_JOINTS},), got {c.shape}")
    low = (motion.joints[..., 2] - c).min(axis=1)
    dz = lowest_height - float(np.percentile(low, percentile))
    root = motion.root_pos.copy()
    root[:, 2] += dz
    return Motion(motion.fps, root, motion.joint_quat, motion.offsets, motion.name, dict(motion.meta))
