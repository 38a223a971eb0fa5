"""The :class:`Motion` type: SMPL-skeleton motion, its forward kinematics and its ``.npz`` file.

A motion is the root (pelvis) trajectory plus every joint's rotation at each frame, on the
SMPL skeleton of :mod:`warp_physdiff.body.skeleton` (Z up, X forward, metres, SMPL joint order).

``.npz`` keys
-------------
======================  ==================  =====================================================
key                     shape               meaning
======================  ==================  =====================================================
``fps``                 ()                  frames per second
``root_pos``            (T, 3)              pelvis joint position in the world [m]
``joint_quat``          (T, 24, 4)          w-x-y-z; row 0 the pelvis's world orientation, row j
                                            the rotation of body j relative to its parent
``joints``              (T, 24, 3)          world joint positions [m] (forward kinematics; written
                                            for readers that need no skeleton, recomputed on load)
``offsets``             (24, 3)             rest offsets the motion lives on [m]
``name``                ()                  optional text
``meta_json``           ()                  optional JSON text of labels (content, style, source...)
======================  ==================  =====================================================

Files written by :func:`save_motions` for a batch hold the same keys with a leading sample axis
(``root_pos`` (N, T, 3), ``joint_quat`` (N, T, 24, 4), ``joints`` (N, T, 24, 3)).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..body import skeleton
from ..fileio import atomic_path
from . import rotations as rot

__all__ = ["Motion", "forward_kinematics", "check_finite", "save_motions", "load_motions"]


def forward_kinematics(root_pos, joint_quat, offsets=skeleton.REST_OFFSETS, parents=skeleton.SMPL_PARENTS):
    """World joint positions and orientations of SMPL-order local rotations.

    Args:
        root_pos: (..., 3) pelvis position [m].
        joint_quat: (..., J, 4) w-x-y-z; row 0 the root's world orientation, the others local.
        offsets: (J, 3) or (..., J, 3) rest offsets in the parent's frame [m].
        parents: parent index per joint, each parent before its child.

    Returns:
        ``(joints (..., J, 3), global_quat (..., J, 4))``, numpy or torch like the inputs.
    """
    is_torch = rot._is_torch(joint_quat)
    if is_torch:
        import torch

        if not rot._is_torch(offsets):
            offsets = np.array(offsets)  # a writable copy (REST_OFFSETS is read-only)
        offsets = torch.as_tensor(offsets, dtype=joint_quat.dtype, device=joint_quat.device)
    else:
        offsets = np.asarray(offsets, dtype=joint_quat.dtype)
    glob = [None] * len(parents)
    pos = [None] * len(parents)
    for j, p in enumerate(parents):
        if p < 0:
            glob[j] = joint_quat[..., j, :]
            pos[j] = root_pos
        else:
            glob[j] = rot.quat_mul(glob[p], joint_quat[..., j, :])
            pos[j] = pos[p] + rot.quat_rotate(glob[p], offsets[..., j, :])
    if is_torch:
        return torch.stack(pos, -2), torch.stack(glob, -2)
    return np.stack(pos, -2), np.stack(glob, -2)


def check_finite(name: str, arr) -> None:
    """Raise ``ValueError`` naming ``name`` and the first frame (axis 0) holding NaN or inf."""
    a = np.asarray(arr)
    if a.dtype.kind not in "fc":
        return
    bad = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1) if a.ndim else ~np.isfinite(a)
    if np.any(bad):
        frame = int(np.argmax(bad)) if a.ndim else 0
        raise ValueError(f"{name}: non-finite value (NaN or inf) at frame {frame}")


@dataclass
class Motion:
    """Motion on the SMPL skeleton (Z up, metres, SMPL joint order).

    Attributes:
        fps: frames per second.
        root_pos: (T, 3) pelvis position in the world [m].
        joint_quat: (T, 24, 4) w-x-y-z; row 0 the pelvis's world orientation, row j > 0 body j's
            rotation relative to its parent (identity everywhere = the rest T-pose).
        offsets: (24, 3) rest offsets [m] (the default skeleton unless the motion was made for
            another body).
        name: free text (clip name).
        meta: labels (content, style, source, caption...), saved as JSON.
    """

    fps: float
    root_pos: np.ndarray
    joint_quat: np.ndarray
    offsets: np.ndarray = field(default_factory=lambda: np.array(skeleton.REST_OFFSETS))
    name: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.root_pos = np.asarray(self.root_pos, dtype=np.float64)
        self.joint_quat = np.asarray(self.joint_quat, dtype=np.float64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps: expected a positive number, got {self.fps!r}")
        if self.root_pos.ndim != 2 or self.root_pos.shape[1] != 3:
            raise ValueError(f"root_pos: expected shape (T, 3), got {self.root_pos.shape}")
        T = self.root_pos.shape[0]
        if T < 1:
            raise ValueError("root_pos: expected at least one frame, got 0")
        if self.joint_quat.shape != (T, skeleton.NUM_JOINTS, 4):
            raise ValueError(
                f"joint_quat: expected shape ({T}, {skeleton.NUM_JOINTS}, 4) to match root_pos, "
                f"got {self.joint_quat.shape}"
            )
        if self.offsets.shape != (skeleton.NUM_JOINTS, 3):
            raise ValueError(f"offsets: expected shape ({skeleton.NUM_JOINTS}, 3), got {self.offsets.shape}")
        check_finite("root_pos", self.root_pos)
        check_finite("joint_quat", self.joint_quat)
        norms = np.linalg.norm(self.joint_quat, axis=-1)
        if np.any(norms < 1e-6):
            frame = int(np.argmax((norms < 1e-6).any(axis=1)))
            raise ValueError(f"joint_quat: zero-length quaternion at frame {frame}")
        self.joint_quat = self.joint_quat / norms[..., None]
        self._fk = None

    @property
    def num_frames(self) -> int:
        return self.root_pos.shape[0]

    @property
    def duration(self) -> float:
        """Length in seconds, (T - 1) / fps."""
        return (self.num_frames - 1) / self.fps

    def _forward(self):
        if self._fk is None:
            self._fk = forward_kinematics(self.root_pos, self.joint_quat, self.offsets)
        return self._fk

    @property
    def joints(self) -> np.ndarray:
        """World joint positions (T, 24, 3) [m] by forward kinematics."""
        return self._forward()[0]

    @property
    def global_quat(self) -> np.ndarray:
        """World orientation of every body (T, 24, 4), w-x-y-z."""
        return self._forward()[1]

    def slice(self, start: int, stop: int | None = None) -> "Motion":
        """Frames ``start:stop`` as a new motion."""
        return Motion(self.fps, self.root_pos[start:stop], self.joint_quat[start:stop], self.offsets,
                      self.name, dict(self.meta))

    # ----------------------------------------------------------------------------- file io
    def to_dict(self) -> dict[str, np.ndarray]:
        d = {
            "fps": np.asarray(self.fps, dtype=np.float64),
            "root_pos": self.root_pos.astype(np.float32),
            "joint_quat": self.joint_quat.astype(np.float32),
            "joints": self.joints.astype(np.float32),
            "offsets": self.offsets.astype(np.float32),
            "name": np.asarray(self.name),
            "meta_json": np.asarray(json.dumps(self.meta)),
        }
        return d

    def save(self, path: str | os.PathLike) -> Path:
        """Write the motion to ``path`` (.npz) atomically; returns the path."""
        return _atomic_savez(Path(path), self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Motion":
        """Read a motion written by :meth:`save` (or the first sample of a batch file)."""
        return load_motions(path)[0]


def _atomic_savez(path: Path, arrays: dict) -> Path:
    if path.suffix != ".npz":
        raise ValueError(f"path: expected a file name ending in .npz, got {str(path)!r}")
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)
    return path


def save_motions(motions: list[Motion], path: str | os.PathLike, extra: dict | None = None) -> Path:
    """Write motions of equal length and fps to one ``.npz`` with a leading sample axis.

    ``extra`` adds arrays (for example per-sample metrics), each with the sample axis first.
    """
    if not motions:
        raise ValueError("motions: expected at least one motion, got none")
    T, fps = motions[0].num_frames, motions[0].fps
    for i, m in enumerate(motions):
        if m.num_frames != T or m.fps != fps:
            raise ValueError(f"motions[{i}]: expected {T} frames at {fps} fps like motions[0], "
                             f"got {m.num_frames} at {m.fps}")
    arrays = {
        "fps": np.asarray(fps, dtype=np.float64),
        "root_pos": np.stack([m.root_pos for m in motions]).astype(np.float32),
        "joint_quat": np.stack([m.joint_quat for m in motions]).astype(np.float32),
        "joints": np.stack([m.joints for m in motions]).astype(np.float32),
        "offsets": motions[0].offsets.astype(np.float32),
        "name": np.asarray([m.name for m in motions]),
        "meta_json": np.asarray([json.dumps(m.meta) for m in motions]),
    }
    arrays.update(extra or {})
    return _atomic_savez(Path(path), arrays)


def load_motions(path: str | os.PathLike) -> list[Motion]:
    """Read every motion in a ``.npz`` written by :meth:`Motion.save` or :func:`save_motions`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no motion file at {str(path)!r}")
    with np.load(path, allow_pickle=False) as z:
        for key in ("fps", "root_pos", "joint_quat"):
            if key not in z:
                raise ValueError(f"{path}: missing key {key!r}; expected a Motion .npz "
                                 "(keys fps, root_pos, joint_quat, ...)")
        fps = float(z["fps"])
        root = np.asarray(z["root_pos"], dtype=np.float64)
        quat = np.asarray(z["joint_quat"], dtype=np.float64)
        offsets = np.asarray(z["offsets"], dtype=np.float64) if "offsets" in z else np.array(skeleton.REST_OFFSETS)
        names = z["name"] if "name" in z else np.asarray("")
        metas = z["meta_json"] if "meta_json" in z else np.asarray("{}")
    if root.ndim == 2:
        return [Motion(fps, root, quat, offsets, str(names), json.loads(str(metas)))]
    n = root.shape[0]
    names = np.broadcast_to(names, (n,))
    metas = np.broadcast_to(metas, (n,))
    return [Motion(fps, root[i], quat[i], offsets, str(names[i]), json.loads(str(metas[i]))) for i in range(n)]
