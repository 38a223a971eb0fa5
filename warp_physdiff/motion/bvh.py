"""BVH (Biovision hierarchy) motion files: reader, forward kinematics and writer.

Any hierarchy and channel order are accepted; position channels may sit on any joint (a position
channel replaces that component of the joint's OFFSET, the usual BVH reading).  Rotation channels
compose in the order listed, intrinsically: ``CHANNELS 3 Zrotation Xrotation Yrotation`` means
``R = Rz Rx Ry`` (column vectors), angles in degrees.

:func:`read_bvh` keeps the file's units and axes; :meth:`Bvh.world_joints` converts to the
project's frame (metres through ``scale``, Z up through ``up``).  Malformed files raise
``ValueError`` with the line number.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["Bvh", "read_bvh", "parse_bvh", "write_bvh", "up_axis_matrix", "motion_to_bvh"]

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


@dataclass
class Bvh:
    """A BVH file's skeleton and motion, in the file's own units and axes.

    Attributes:
        names: joint names in file order (parents before children), length J.
        parents: parent index of each joint (-1 for a root), length J.
        offsets: (J, 3) joint offsets in the parent's frame [file units].
        channels: per joint the channel names in file order (tuple of names from
            ``Xposition ... Zrotation``).
        end_sites: per joint the ``End Site`` offset (3,) or None.
        frame_time: seconds per frame.
        values: (T, C) channel values, C = total number of channels, in file order.
    """

    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: list[np.ndarray | None]
    frame_time: float
    values: np.ndarray = field(repr=False)

    @property
    def num_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        return self.names.index(name)

    def channel_slices(self) -> list[slice]:
        """Column range of each joint's channels in :attr:`values`."""
        out, c = [], 0
        for ch in self.channels:
            out.append(slice(c, c + len(ch)))
            c += len(ch)
        return out

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Local translations (T, J, 3) [file units] and rotation matrices (T, J, 3, 3)."""
        T, J = self.num_frames, len(self.names)
        trans = np.broadcast_to(self.offsets, (T, J, 3)).copy()
        rmat = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
        for j, (ch, sl) in enumerate(zip(self.channels, self.channel_slices())):
            vals = self.values[:, sl]
            rot_axes, rot_cols = [], []
            for k, c in enumerate(ch):
                if c.endswith("position"):
                    trans[:, j, "XYZ".index(c[0])] = vals[:, k]
                else:
                    rot_axes.append(c[0])
                    rot_cols.append(k)
            if rot_axes:
                rmat[:, j] = Rotation.from_euler("".join(rot_axes), vals[:, rot_cols], degrees=True).as_matrix()
        return trans, rmat

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (T, J, 3) [file units] and rotations (T, J, 3, 3), file axes."""
        trans, rmat = self.local_transforms()
        pos = np.empty_like(trans)
        glob = np.empty_like(rmat)
        for j, p in enumerate(self.parents):
            if p < 0:
                pos[:, j] = trans[:, j]
                glob[:, j] = rmat[:, j]
            else:
                pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", glob[:, p], trans[:, j])
                glob[:, j] = glob[:, p] @ rmat[:, j]
        return pos, glob

    def world_joints(self, scale: float = 1.0, up: str = "y") -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (T, J, 3) [m] and rotations (T, J, 3, 3) in a Z-up frame.

        Args:
            scale: metres per file unit (0.01 for centimetres).
            up: the file's up axis, ``"y"`` or ``"z"``.  A Y-up file maps ``(x, y, z) -> (z, x, y)``
                (a proper rotation, :func:`warp_physdiff.body.skeleton.yup_to_zup`); heading is
                normalised later by the retargeting.
        """
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale: expected a positive number of metres per unit, got {scale!r}")
        P = up_axis_matrix(up)
        pos, glob = self.forward_kinematics()
        return scale * pos @ P.T, P @ glob @ P.T


def up_axis_matrix(up: str) -> np.ndarray:
    """The rotation (3, 3) taking a file frame with the given up axis (``"y"`` / ``"z"``) to Z up."""
    if up == "y":
        return np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    if up == "z":
        return np.eye(3)
    raise ValueError(f"up: expected 'y' or 'z', got {up!r}")


def _err(src: str, line: int, msg: str) -> ValueError:
    return ValueError(f"{src}:{line}: {msg}")


def parse_bvh(text: str, source: str = "<bvh>") -> Bvh:
    """Parse BVH text; ``source`` names the file in error messages."""
    lines = text.splitlines()
    tokens: list[tuple[str, int]] = []
    motion_line = None
    for ln, line in enumerate(lines, 1):
        parts = line.split()
        if parts and parts[0] == "MOTION":
            motion_line = ln
            break
        tokens.extend((p, ln) for p in parts)
    pos = 0

    def take(what: str) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            last = tokens[-1][1] if tokens else 1
            raise _err(source, last, f"unexpected end of hierarchy, expected {what}")
        t = tokens[pos]
        pos += 1
        return t

    def take_float(what: str) -> float:
        tok, ln = take(what)
        try:
            return float(tok)
        except ValueError:
            raise _err(source, ln, f"expected a number for {what}, got {tok!r}") from None

    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[tuple[str, ...]] = []
    end_sites: list[np.ndarray | None] = []

    tok, ln = take("HIERARCHY")
    if tok != "HIERARCHY":
        raise _err(source, ln, f"expected 'HIERARCHY', got {tok!r}")

    def parse_joint(parent: int, kind: str) -> None:
        name_tok, ln = take("a joint name")
        idx = len(names)
        names.append(name_tok)
        parents.append(parent)
        offsets.append(np.zeros(3))
        channels.append(())
        end_sites.append(None)
        tok, ln = take("'{'")
        if tok != "{":
            raise _err(source, ln, f"expected '{{' after {kind} {name_tok}, got {tok!r}")
        while True:
            tok, ln = take("'}'")
            if tok == "}":
                return
            if tok == "OFFSET":
                offsets[idx] = np.array([take_float("OFFSET") for _ in range(3)])
            elif tok == "CHANNELS":
                ntok, nln = take("a channel count")
                try:
                    n = int(ntok)
                except ValueError:
                    raise _err(source, nln, f"expected an integer channel count, got {ntok!r}") from None
                chans = []
                for _ in range(n):
                    c, cln = take("a channel name")
                    if c not in _CHANNELS:
                        raise _err(source, cln, f"unknown channel {c!r} (channel count mismatch or a typo); "
                                                f"expected one of {', '.join(_CHANNELS)}")
                    chans.append(c)
                channels[idx] = tuple(chans)
            elif tok == "JOINT":
                parse_joint(idx, "JOINT")
            elif tok == "End":
                site, sln = take("'Site'")
                if site != "Site":
                    raise _err(source, sln, f"expected 'Site' after 'End', got {site!r}")
                b, bln = take("'{'")
                if b != "{":
                    raise _err(source, bln, f"expected '{{' after End Site, got {b!r}")
                o, oln = take("OFFSET")
                if o != "OFFSET":
                    raise _err(source, oln, f"expected OFFSET in End Site, got {o!r}")
                end_sites[idx] = np.array([take_float("End Site OFFSET") for _ in range(3)])
                c, cln = take("'}'")
                if c != "}":
                    raise _err(source, cln, f"expected '}}' closing End Site, got {c!r}")
            else:
                raise _err(source, ln, f"unknown keyword {tok!r} in joint {name_tok}; expected OFFSET, "
                                       "CHANNELS, JOINT, End Site or '}'")

    while pos < len(tokens):
        tok, ln = take("ROOT")
        if tok != "ROOT":
            raise _err(source, ln, f"unknown keyword {tok!r}; expected ROOT or MOTION")
        parse_joint(-1, "ROOT")
    if not names:
        raise _err(source, tokens[-1][1] if tokens else 1, "no ROOT joint in the hierarchy")
    if motion_line is None:
        raise _err(source, len(lines), "missing MOTION block")

    num_ch = sum(len(c) for c in channels)

    def header(ln: int, key: str) -> str:
        if ln > len(lines):
            raise _err(source, len(lines), f"truncated motion block: expected '{key}' line")
        line = lines[ln - 1].strip()
        if not line.startswith(key):
            raise _err(source, ln, f"expected '{key} ...', got {line[:40]!r}")
        return line[len(key):].strip()

    frames_txt = header(motion_line + 1, "Frames:")
    try:
        num_frames = int(frames_txt)
    except ValueError:
        raise _err(source, motion_line + 1, f"expected an integer frame count, got {frames_txt!r}") from None
    ft_txt = header(motion_line + 2, "Frame Time:")
    try:
        frame_time = float(ft_txt)
    except ValueError:
        raise _err(source, motion_line + 2, f"expected a number of seconds, got {ft_txt!r}") from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise _err(source, motion_line + 2, f"expected a positive frame time, got {frame_time}")
    first = motion_line + 3  # 1-based line number of frame 0
    rows = lines[first - 1:first - 1 + num_frames]
    # trailing blank lines are fine; blank lines inside the block are not
    if len(rows) < num_frames or any(not r.strip() for r in rows):
        got = next((k for k, r in enumerate(rows) if not r.strip()), len(rows))
        raise _err(source, first + got, f"truncated motion block: 'Frames: {num_frames}' but only {got} "
                                        "frame lines")
    for r in lines[first - 1 + num_frames:]:
        if r.strip():
            ln = lines.index(r, first - 1 + num_frames) + 1
            raise _err(source, ln, f"more frame lines than 'Frames: {num_frames}'")
    split = [r.split() for r in rows]
    for k, s in enumerate(split):
        if len(s) != num_ch:
            raise _err(source, first + k, f"channel count mismatch: the hierarchy has {num_ch} channels, "
                                          f"this frame has {len(s)} values")
    try:
        values = np.array(split, dtype=np.float64).reshape(num_frames, num_ch)
    except ValueError:
        for k, s in enumerate(split):
            for v in s:
                try:
                    float(v)
                except ValueError:
                    raise _err(source, first + k, f"expected a number, got {v!r}") from None
        raise
    if not np.all(np.isfinite(values)):
        k = int(np.argmax(~np.isfinite(values).all(axis=1)))
        raise _err(source, first + k, "non-finite value (NaN or inf) in frame")
    return Bvh(names, parents, np.array(offsets).reshape(-1, 3), channels, end_sites, frame_time, values)


def read_bvh(path: str | os.PathLike) -> Bvh:
    """Read a ``.bvh`` file (see :func:`parse_bvh`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no BVH file at {str(path)!r}")
    return parse_bvh(path.read_text(encoding="utf-8", errors="replace"), str(path))


def _fmt(x: float) -> str:
    s = f"{x:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def write_bvh(bvh: Bvh, path: str | os.PathLike) -> Path:
    """Write ``bvh`` to ``path``; :func:`read_bvh` of the result gives the same skeleton and values
    (to 1e-6 of a file unit / degree)."""
    J = len(bvh.names)
    children: dict[int, list[int]] = {j: [] for j in range(J)}
    for j, p in enumerate(bvh.parents):
        if p >= 0:
            children[p].append(j)
    out = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        out.append(f"{ind}{'ROOT' if bvh.parents[j] < 0 else 'JOINT'} {bvh.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}  OFFSET {' '.join(_fmt(v) for v in bvh.offsets[j])}")
        if bvh.channels[j]:
            out.append(f"{ind}  CHANNELS {len(bvh.channels[j])} {' '.join(bvh.channels[j])}")
        for c in children[j]:
            emit(c, depth + 1)
        if bvh.end_sites[j] is not None:
            out.append(f"{ind}  End Site")
            out.append(f"{ind}  {{")
            out.append(f"{ind}    OFFSET {' '.join(_fmt(v) for v in bvh.end_sites[j])}")
            out.append(f"{ind}  }}")
        out.append(f"{ind}}}")

    # file order must be depth-first for the channel columns to line up
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c in children[j]:
            visit(c)

    for j in range(J):
        if bvh.parents[j] < 0:
            visit(j)
    if order != list(range(J)):
        raise ValueError("bvh: joints must be in depth-first file order (parents before children, "
                         "each subtree contiguous)")
    for j in range(J):
        if bvh.parents[j] < 0:
            emit(j, 0)
    out.append("MOTION")
    out.append(f"Frames: {bvh.num_frames}")
    out.append(f"Frame Time: {bvh.frame_time:.8f}")
    for row in bvh.values:
        out.append(" ".join(_fmt(v) for v in row))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return path


def motion_to_bvh(motion, units_per_metre: float = 1.0, up: str = "z") -> Bvh:
    """A :class:`~warp_physdiff.motion.motion.Motion` as a BVH on the SMPL skeleton (for animation tools).

    Joints are named as in :data:`warp_physdiff.body.skeleton.SMPL_JOINT_NAMES`, in depth-first
    order; the pelvis has 6 channels (``Xposition Yposition Zposition Zrotation Yrotation
    Xrotation``), the others 3 (``Zrotation Yrotation Xrotation``); leaves get an End Site half
    their own bone's length further on.

    Args:
        motion: the motion.
        units_per_metre: file units per metre (100 for centimetres).
        up: the file's up axis, ``"z"`` (the project's frame) or ``"y"`` (most animation tools;
            the inverse of :meth:`Bvh.world_joints`'s mapping).
    """
    from ..body import skeleton

    if not (np.isfinite(units_per_metre) and units_per_metre > 0):
        raise ValueError(f"units_per_metre: expected a positive number, got {units_per_metre!r}")
    P = up_axis_matrix(up)  # file -> Z up
    order = list(skeleton.DFS_TO_SMPL)
    names = [skeleton.SMPL_JOINT_NAMES[i] for i in order]
    parents = list(skeleton.DFS_PARENTS)
    off_z = np.asarray(motion.offsets)[order]
    offsets = units_per_metre * off_z @ P  # rows: P^T v
    children = {k: [c for c, p in enumerate(parents) if p == k] for k in range(len(order))}
    end_sites = [0.5 * offsets[k] if not children[k] and parents[k] >= 0 else None for k in range(len(order))]
    rmat = P.T @ np.asarray(Rotation.from_quat(motion.joint_quat[:, order][..., [1, 2, 3, 0]].reshape(-1, 4))
                            .as_matrix()).reshape(motion.num_frames, len(order), 3, 3) @ P
    euler = Rotation.from_matrix(rmat.reshape(-1, 3, 3)).as_euler("ZYX", degrees=True)
    euler = euler.reshape(motion.num_frames, len(order) * 3)
    root = units_per_metre * motion.root_pos @ P
    values = np.concatenate([root, euler], 1)
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")]
    channels += [("Zrotation", "Yrotation", "Xrotation")] * (len(order) - 1)
    return Bvh(names, parents, offsets, channels, end_sites, 1.0 / motion.fps, values)
