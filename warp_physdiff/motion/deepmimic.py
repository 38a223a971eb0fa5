"""DeepMimic motion clips (``humanoid3d_*.txt``) and their character file.

The character file (``humanoid3d_character.txt``) lists joints in ID order with a parent, a type
(``none`` for the root, ``spherical``, ``revolute`` or ``fixed``) and an attachment offset in the
parent's frame (metres, Y up, the character faces +X with its right side towards +Z).  A clip is
``{"Loop": "wrap" | "none", "Frames": [[dt, root_pos(3), root_quat(4), then per non-root joint in
ID order: 4 numbers (w x y z) for a spherical joint, 1 angle [rad] for a revolute joint (about
the joint's Z axis), nothing for a fixed joint], ...]}``; ``dt`` is the duration of the frame
[s] and varies between and within clips.

:meth:`DeepMimicClip.world_joints` returns positions in the project's Z-up frame: DeepMimic's
``(x, y, z)`` maps to ``(x, -z, y)`` (X forward, Y left, Z up; a proper rotation).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import rotations as rot
from .ops import resample_times

__all__ = ["DeepMimicCharacter", "DeepMimicClip", "read_character", "read_clip", "DM_TO_ZUP"]

DM_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Rotation taking DeepMimic's Y-up frame (X forward, Z right) to ours (X forward, Y left, Z up)."""

_DOFS = {"none": 7, "spherical": 4, "revolute": 1, "fixed": 0}


@dataclass
class DeepMimicCharacter:
    """A DeepMimic character's joint tree.

    Attributes:
        names: joint names in ID order, length J.
        parents: parent ID of each joint (-1 for the root).
        types: ``none`` (root), ``spherical``, ``revolute`` or ``fixed`` per joint.
        offsets: (J, 3) attachment offsets in the parent's frame [m], DeepMimic's Y-up axes.
    """

    names: list[str]
    parents: list[int]
    types: list[str]
    offsets: np.ndarray

    @property
    def frame_size(self) -> int:
        """Numbers per clip frame: dt, root position and quaternion, then the joints' dofs."""
        return 1 + 3 + sum(_DOFS[t] for t in self.types[1:]) + 4


def read_character(path: str | os.PathLike) -> DeepMimicCharacter:
    """Read ``humanoid3d_character.txt`` (JSON with ``Skeleton.Joints``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no DeepMimic character file at {str(path)!r}")
    try:
        data = json.loads(path.read_text())
        joints = data["Skeleton"]["Joints"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: expected a DeepMimic character file (JSON with Skeleton.Joints): {exc}") from None
    joints = sorted(joints, key=lambda j: j["ID"])
    names, parents, types, offsets = [], [], [], []
    for k, j in enumerate(joints):
        if j["ID"] != k:
            raise ValueError(f"{path}: joint IDs must be 0..J-1, got {j['ID']} at position {k}")
        t = j["Type"]
        if t not in _DOFS:
            raise ValueError(f"{path}: joint {j['Name']!r} has unknown Type {t!r}; expected one of {sorted(_DOFS)}")
        if (j["Parent"] < 0) != (k == 0):
            raise ValueError(f"{path}: joint 0 must be the only root (Parent -1); joint {j['Name']!r} is not")
        if j["Parent"] >= k:
            raise ValueError(f"{path}: joint {j['Name']!r} must come after its parent")
        names.append(j["Name"])
        parents.append(int(j["Parent"]))
        types.append(t)
        offsets.append([float(j["AttachX"]), float(j["AttachY"]), float(j["AttachZ"])])
    return DeepMimicCharacter(names, parents, types, np.asarray(offsets))


@dataclass
class DeepMimicClip:
    """A DeepMimic clip on its character.

    Attributes:
        character: the joint tree.
        times: (T,) time of each frame [s], from the cumulative frame durations.
        root_pos: (T, 3) root position [m], DeepMimic axes.
        local_quat: (T, J, 4) w-x-y-z rotation of every joint in its parent (root: world);
            revolute joints as rotations about Z, fixed joints identity.
        loop: True for ``"Loop": "wrap"`` clips (the last frame is the first pose again).
        name: the clip name.
    """

    character: DeepMimicCharacter
    times: np.ndarray
    root_pos: np.ndarray
    local_quat: np.ndarray
    loop: bool
    name: str = ""

    def resampled(self, fps: float) -> "DeepMimicClip":
        """The clip at a constant ``fps`` (slerp at ``k / fps`` from the first frame's time)."""
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a positive number, got {fps!r}")
        duration = self.times[-1] - self.times[0]
        n = int(np.floor(duration * fps + 1e-6)) + 1
        t = self.times[0] + np.arange(n) / fps
        pos, q = resample_times(self.times, self.root_pos, self.local_quat, t)
        return DeepMimicClip(self.character, t - t[0], pos, q, self.loop, self.name)

    def world_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (T, J, 3) [m] and body rotations (T, J, 3, 3) in the Z-up frame."""
        ch = self.character
        T, J = self.local_quat.shape[:2]
        pos = np.zeros((T, J, 3))
        glob = np.zeros((T, J, 4))
        for j, p in enumerate(ch.parents):
            if p < 0:
                pos[:, j] = self.root_pos
                glob[:, j] = self.local_quat[:, j]
            else:
                glob[:, j] = rot.quat_mul(glob[:, p], self.local_quat[:, j])
                pos[:, j] = pos[:, p] + rot.quat_rotate(glob[:, p], np.broadcast_to(ch.offsets[j], (T, 3)))
        P = DM_TO_ZUP
        R = rot.quat_to_matrix(glob)
        return pos @ P.T, P @ R @ P.T


def read_clip(path: str | os.PathLike, character: DeepMimicCharacter) -> DeepMimicClip:
    """Read a DeepMimic clip on ``character``; errors name the file and the frame."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no DeepMimic clip at {str(path)!r}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    if not isinstance(data, dict) or "Frames" not in data:
        raise ValueError(f"{path}: expected a JSON object with 'Frames' (a DeepMimic clip)")
    loop = data.get("Loop", "none")
    if loop not in ("wrap", "none"):
        raise ValueError(f"{path}: 'Loop' must be 'wrap' or 'none', got {loop!r}")
    frames = data["Frames"]
    n = character.frame_size
    if not frames:
        raise ValueError(f"{path}: 'Frames' is empty")
    for k, f in enumerate(frames):
        if not isinstance(f, list) or len(f) != n:
            got = len(f) if isinstance(f, list) else type(f).__name__
            raise ValueError(f"{path}: frame {k} has {got} numbers; the character needs {n}")
    try:
        arr = np.asarray(frames, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: frames must hold numbers only") from None
    if not np.all(np.isfinite(arr)):
        k = int(np.argmax(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{path}: non-finite value (NaN or inf) at frame {k}")
    dt = arr[:, 0]
    if np.any(dt[:-1] <= 0):
        k = int(np.argmax(dt[:-1] <= 0))
        raise ValueError(f"{path}: frame {k} has a non-positive duration {dt[k]}")
    times = np.concatenate([[0.0], np.cumsum(dt[:-1])])
    T, J = arr.shape[0], len(character.names)
    quat = np.zeros((T, J, 4))
    quat[..., 0] = 1.0
    quat[:, 0] = arr[:, 4:8]
    c = 8
    for j in range(1, J):
        t = character.types[j]
        if t == "spherical":
            quat[:, j] = arr[:, c:c + 4]
            c += 4
        elif t == "revolute":
            ang = arr[:, c]
            quat[:, j] = np.stack([np.cos(0.5 * ang), 0 * ang, 0 * ang, np.sin(0.5 * ang)], -1)
            c += 1
    quat = rot.quat_normalize(quat)
    return DeepMimicClip(character, times, arr[:, 1:4].copy(), quat, loop == "wrap", path.stem)
