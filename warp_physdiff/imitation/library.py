"""Motion library: reference clips as device tensors, sampled per env with counter-based RNG.

Every clip's frames are concatenated into ``[F, ...]`` tensors on one device (``F`` frames in
all), with per-clip ``clip_offset`` and ``clip_length``; a (clip, frame) pair addresses global
frame ``clip_offset[clip] + frame``. Bodies are in the simulator's **depth-first order**
(:data:`warp_physdiff.body.skeleton.DFS_TO_SMPL`), quaternions w-x-y-z, Z up, metres, seconds.

Velocities are finite differences at the library's fps: central differences inside a clip,
one-sided at its first and last frames. Angular velocities come from the relative rotation
between the neighbouring frames (its rotation vector over the time between them):

* ``body_ang_vel`` world frame, from ``q(t+1) q(t-1)^*``;
* ``root_ang_vel_local`` the root's in its own frame (the world rate rotated into ``q(t)``);
* ``joint_ang_vel`` each ball joint's relative to its parent in the child frame: the same
  for its local rotation ``r`` (``r(t+1) r(t-1)^*`` rotated into ``r(t)``) -- the simulator's
  ``qd`` convention.

Sampling
--------
:meth:`MotionLibrary.sample_starts` draws a (clip, start frame) per env from a counter-based
random stream: the uniform number of env ``e`` in episode ``k`` is a hash of
``(seed, e, k, stream)``. Nothing depends on how envs are spread over devices or on the order of
calls, so training can be split across GPUs by giving each its global env ids. Starts are
uniform over every frame that has a successor (long clips are drawn more often).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from ..body import skeleton
from ..motion import rotations as rot
from ..motion.motion import Motion, forward_kinematics

__all__ = ["ReferenceFrames", "StartSegments", "MotionLibrary", "hash_uniform", "load_corpus_motions", "save_motion_pack",
           "load_motion_pack"]

_M32 = 0xFFFFFFFF
_CHUNK_FRAMES = 1024
"""frames (clips x length) computed together when a library is built"""


def _mul32(x: torch.Tensor, c: int) -> torch.Tensor:
    """``x * c mod 2^32`` for int64 tensors holding 32-bit values, without int64 overflow."""
    lo, hi = c & 0xFFFF, c >> 16
    return (x * lo + (((x * hi) & 0xFFFF) << 16)) & _M32


def _hash32(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer mixing function (Wellons' "lowbias32") on int64 tensors."""
    x = x & _M32
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


def hash_uniform(seed: int, env_ids: torch.Tensor, episode: torch.Tensor, stream: int = 0) -> torch.Tensor:
    """Counter-based uniform numbers in [0, 1): one per (seed, env id, episode, stream).

    ``env_ids`` and ``episode`` are integer tensors of one shape ``[k]`` (broadcastable); returns
    float32 ``[k]`` on their device. The same inputs always give the same numbers.
    """
    e = env_ids.to(torch.int64)
    k = episode.to(torch.int64)
    h = _hash32(torch.full_like(e, (int(seed) * 0x9E3779B1 + int(stream) * 0x85EBCA77) & _M32))
    h = _hash32(h ^ (e & _M32))
    h = _hash32(h ^ ((e >> 32) & _M32) ^ 0x27D4EB2F)
    h = _hash32(h ^ (k & _M32))
    h = _hash32(h ^ ((k >> 32) & _M32) ^ 0x165667B1)
    return (h >> 8).to(torch.float32) * (1.0 / 16777216.0)


@dataclass
class StartSegments:
    """A library's start frames (every frame with a successor) in segments of up to
    ``segment_frames`` consecutive start frames of one clip, ``S`` segments in clip order.

    Attributes:
        segment_frames: the segment length [frames].
        clip: each segment's clip ``[S]`` (int64).
        first: each segment's first start frame in its clip ``[S]``.
        count: each segment's number of start frames ``[S]`` (>= 1).
        clip_offset: each clip's first segment ``[num_clips]``.
    """

    segment_frames: int
    clip: torch.Tensor
    first: torch.Tensor
    count: torch.Tensor
    clip_offset: torch.Tensor

    @property
    def num_segments(self) -> int:
        return int(self.clip.shape[0])

    def of(self, clip: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
        """The segment ``[k]`` holding start frame ``frame`` ``[k]`` of ``clip`` ``[k]``."""
        return self.clip_offset[clip] + torch.div(frame, self.segment_frames, rounding_mode="floor")

    def sample(self, weight: torch.Tensor, u_segment: torch.Tensor, u_frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(clip ``[k]``, start frame ``[k]``): a segment drawn in proportion to ``weight`` ``[S]``
        (non-negative, not all 0) by the uniforms ``u_segment`` ``[k]``, a start frame uniform in
        it by ``u_frame`` ``[k]``. No host synchronisation."""
        cum = torch.cumsum(weight.to(torch.float64), 0)
        target = u_segment.to(torch.float64) * cum[-1]
        seg = torch.searchsorted(cum, target, right=True).clamp_(max=self.num_segments - 1)
        count = self.count[seg]
        off = torch.minimum((u_frame.to(torch.float64) * count).to(torch.int64), count - 1)
        return self.clip[seg], self.first[seg] + off


@dataclass
class ReferenceFrames:
    """Reference data of ``k`` (clip, frame) pairs; bodies in depth-first order, ``J = 24``.

    Attributes:
        root_pos: pelvis position, world [m], ``[k, 3]``.
        root_quat: pelvis orientation, world, w-x-y-z, ``[k, 4]``.
        local_quat: each body's rotation relative to its parent (row 0: the root's world
            orientation), ``[k, J, 4]``.
        body_pos: world position of each body's joint [m], ``[k, J, 3]``.
        body_quat: world orientation of each body, ``[k, J, 4]``.
        body_lin_vel: world velocity of each body's joint [m/s], ``[k, J, 3]``.
        body_ang_vel: world angular velocity of each body [rad/s], ``[k, J, 3]``.
        root_ang_vel_local: the root's angular velocity in its own frame [rad/s], ``[k, 3]``.
        joint_ang_vel: ball-joint velocities relative to the parent, child frame [rad/s],
            ``[k, J - 1, 3]`` (bodies 1..J-1).
    """

    root_pos: torch.Tensor
    root_quat: torch.Tensor
    local_quat: torch.Tensor
    body_pos: torch.Tensor
    body_quat: torch.Tensor
    body_lin_vel: torch.Tensor
    body_ang_vel: torch.Tensor
    root_ang_vel_local: torch.Tensor
    joint_ang_vel: torch.Tensor

    def index(self, idx: torch.Tensor) -> "ReferenceFrames":
        """The rows ``idx`` of every field."""
        return ReferenceFrames(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    def sim_q(self) -> torch.Tensor:
        """Generalized positions in the simulator's layout, ``[k, 7 + 4 (J - 1)]``."""
        k = self.root_pos.shape[0]
        return torch.cat([self.root_pos, self.local_quat[:, 0], self.local_quat[:, 1:].reshape(k, -1)], -1)

    def sim_qd(self) -> torch.Tensor:
        """Generalized velocities in the simulator's layout, ``[k, 6 + 3 (J - 1)]``: root linear
        velocity (world), root angular velocity (root frame), joint velocities (child frames)."""
        k = self.root_pos.shape[0]
        return torch.cat([self.body_lin_vel[:, 0], self.root_ang_vel_local, self.joint_ang_vel.reshape(k, -1)], -1)


def _central(x, fps: float):
    """Central finite differences along axis 0 (one-sided at the ends), times ``fps``; a numpy
    array or a torch tensor (time first) in, the same kind out."""
    v = x * 0.0 + 0.0  # a new array or tensor of the same kind, dtype and device
    if x.shape[0] == 1:
        return v
    v[1:-1] = (x[2:] - x[:-2]) * (0.5 * fps)
    v[0] = (x[1] - x[0]) * fps
    v[-1] = (x[-1] - x[-2]) * fps
    return v


def _rot_rate(q: np.ndarray, fps: float, world: bool) -> np.ndarray:
    """Angular velocity (T, ..., 3) of unit quaternions (T, ..., 4) by finite differences.

    The world-frame rate is the rotation vector of ``q(t+1) q(t-1)^*`` over the time between the
    two frames (one-sided at the ends); with ``world`` False it is expressed in the moving frame
    ``q(t)`` (exact for constant rates in either frame).
    """
    T = q.shape[0]
    if T == 1:
        return np.zeros(q.shape[:-1] + (3,))
    prev = np.concatenate([q[:1], q[:-2], q[-2:-1]], 0)
    nxt = np.concatenate([q[1:2], q[2:], q[-1:]], 0)
    span = np.full((T,) + (1,) * (q.ndim - 1), 2.0 / fps)
    span[0] = span[-1] = 1.0 / fps
    w = rot.quat_to_rotvec(rot.quat_mul(nxt, rot.quat_conj(prev))) / span
    return w if world else rot.quat_rotate_inv(q, w)


def _reference_arrays(motions: list[Motion], lengths: np.ndarray, fps: float, offsets: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of :class:`ReferenceFrames` (float64 numpy, ``[F, ...]``, the clips concatenated
    in order) of ``motions``. Clips of one length are computed together, time-first ``(T, n, ...)``:
    every operation is elementwise across clips, so the values are those of clip-by-clip work."""
    order = skeleton.DFS_TO_SMPL
    J = skeleton.NUM_JOINTS
    F = int(lengths.sum())
    shapes = {"root_pos": (3,), "root_quat": (4,), "local_quat": (J, 4), "body_pos": (J, 3), "body_quat": (J, 4),
              "body_lin_vel": (J, 3), "body_ang_vel": (J, 3), "root_ang_vel_local": (3,), "joint_ang_vel": (J - 1, 3)}
    cols = {k: np.empty((F,) + v) for k, v in shapes.items()}
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    groups: dict[int, list[int]] = {}
    for i, n in enumerate(lengths):
        groups.setdefault(int(n), []).append(i)
    # in chunks of about _CHUNK_FRAMES frames: arrays that stay in the CPU's caches (one array of
    # every clip of a large batch costs more in memory traffic than the Python loop it saves)
    chunks = [(T, idx[a:a + max(1, _CHUNK_FRAMES // T)]) for T, idx in groups.items()
              for a in range(0, len(idx), max(1, _CHUNK_FRAMES // T))]
    for T, idx in chunks:
        root = np.stack([motions[i].root_pos for i in idx], 1)  # (T, n, 3)
        local = rot.quat_continuous(np.stack([motions[i].joint_quat for i in idx], 1), axis=0)
        pos, glob = forward_kinematics(root, local, offsets)
        glob = rot.quat_continuous(glob, axis=0)
        local, pos, glob = local[:, :, order], pos[:, :, order], glob[:, :, order]
        vals = {"root_pos": root, "root_quat": local[:, :, 0], "local_quat": local, "body_pos": pos,
                "body_quat": glob, "body_lin_vel": _central(pos, fps), "body_ang_vel": _rot_rate(glob, fps, world=True),
                "root_ang_vel_local": _rot_rate(local[:, :, 0], fps, world=False),
                "joint_ang_vel": _rot_rate(local[:, :, 1:], fps, world=False)}
        rows = (starts[idx][None, :] + np.arange(T)[:, None]).reshape(-1)  # (T * n,) time-major
        for k, v in vals.items():
            cols[k][rows] = v.reshape((T * len(idx),) + shapes[k])
    return cols


def _quat_continuous_torch(q: torch.Tensor) -> torch.Tensor:
    """:func:`~warp_physdiff.motion.rotations.quat_continuous` along dim 0 of a torch tensor
    (T, ..., 4), with the same rule (a dot of 0 or NaN keeps the frame's sign)."""
    if q.shape[0] < 2:
        return q.clone()
    d = (q[1:] * q[:-1]).sum(-1, keepdim=True)
    zero = torch.zeros_like(d[:1], dtype=torch.int64)
    neg = torch.cat([zero, torch.cumsum((d < 0).to(torch.int64), 0)], 0)
    reset = torch.cat([torch.ones_like(d[:1], dtype=torch.bool), ~((d < 0) | (d > 0))], 0)
    t = torch.arange(q.shape[0], device=q.device).reshape((-1,) + (1,) * (q.ndim - 1)).expand_as(neg)
    last = torch.cummax(torch.where(reset, t, torch.zeros_like(t)), 0).values
    flips = neg - torch.gather(neg, 0, last)
    return torch.where(flips % 2 == 1, -q, q)


def _rot_rate_torch(q: torch.Tensor, fps: float, world: bool) -> torch.Tensor:
    """:func:`_rot_rate` of a torch tensor (time first)."""
    T = q.shape[0]
    if T == 1:
        return torch.zeros(q.shape[:-1] + (3,), dtype=q.dtype, device=q.device)
    prev = torch.cat([q[:1], q[:-2], q[-2:-1]], 0)
    nxt = torch.cat([q[1:2], q[2:], q[-1:]], 0)
    span = torch.full((T,) + (1,) * (q.ndim - 1), 2.0 / fps, dtype=q.dtype, device=q.device)
    span[0] = span[-1] = 1.0 / fps
    w = rot.quat_to_rotvec(rot.quat_mul(nxt, rot.quat_conj(prev))) / span
    return w if world else rot.quat_rotate_inv(q, w)


def _reference_tensors(motions: list[Motion], lengths: np.ndarray, fps: float, offsets: np.ndarray,
                       device: torch.device) -> dict[str, torch.Tensor]:
    """:func:`_reference_arrays` computed by torch on ``device`` (float64, then float32 tensors
    there): one host-to-device copy per clip length. The arithmetic is the same; the
    transcendental functions of another device may differ in the last bits (float64), which
    the float32 results almost never show (``tests/test_projection_host.py``)."""
    order = torch.as_tensor(skeleton.DFS_TO_SMPL, device=device)
    J = skeleton.NUM_JOINTS
    F = int(lengths.sum())
    f64 = torch.float64
    shapes = {"root_pos": (3,), "root_quat": (4,), "local_quat": (J, 4), "body_pos": (J, 3), "body_quat": (J, 4),
              "body_lin_vel": (J, 3), "body_ang_vel": (J, 3), "root_ang_vel_local": (3,), "joint_ang_vel": (J - 1, 3)}
    cols = {k: torch.empty((F,) + v, dtype=torch.float32, device=device) for k, v in shapes.items()}
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    off = torch.as_tensor(np.array(offsets, dtype=np.float64), device=device)
    groups: dict[int, list[int]] = {}
    for i, n in enumerate(lengths):
        groups.setdefault(int(n), []).append(i)
    for T, idx in groups.items():
        host = np.concatenate([np.stack([motions[i].root_pos for i in idx], 1),
                               np.stack([motions[i].joint_quat for i in idx], 1).reshape(T, len(idx), J * 4)], -1)
        x = torch.as_tensor(host, dtype=f64).to(device)
        root = x[..., :3]
        local = _quat_continuous_torch(x[..., 3:].reshape(T, len(idx), J, 4))
        pos, glob = forward_kinematics(root, local, off)
        glob = _quat_continuous_torch(glob)
        local, pos, glob = local[:, :, order], pos[:, :, order], glob[:, :, order]
        vals = {"root_pos": root, "root_quat": local[:, :, 0], "local_quat": local, "body_pos": pos,
                "body_quat": glob, "body_lin_vel": _central(pos, fps),
                "body_ang_vel": _rot_rate_torch(glob, fps, world=True),
                "root_ang_vel_local": _rot_rate_torch(local[:, :, 0], fps, world=False),
                "joint_ang_vel": _rot_rate_torch(local[:, :, 1:], fps, world=False)}
        rows = torch.as_tensor((starts[idx][None, :] + np.arange(T)[:, None]).reshape(-1), device=device)
        for k, v in vals.items():
            cols[k][rows] = v.reshape((T * len(idx),) + shapes[k]).to(torch.float32)
    return cols


def load_corpus_motions(corpus: str | Path, split: str = "train", max_clips: int | None = None,
                        exclude_mirrored: bool = False) -> list[Motion]:
    """The motions of one split of a corpus folder (``index.json`` + ``motions/<id>.npz``), or of
    a motion pack (a ``.npz`` file from :func:`save_motion_pack`, whose split it already is)."""
    corpus = Path(corpus)
    if corpus.suffix == ".npz" and corpus.is_file():
        motions = load_motion_pack(corpus)
        return motions[:max_clips] if max_clips is not None else motions
    clips = _corpus_clips(corpus, split)
    if exclude_mirrored:
        clips = [c for c in clips if not c.get("mirrored", False)]
    if max_clips is not None:
        clips = clips[:max_clips]
    motions = []
    for c in clips:
        m = Motion.load(corpus / c["motion"])
        m.name = m.name or c["id"]
        motions.append(m)
    return motions


def _corpus_clips(corpus: Path, split: str) -> list[dict]:
    index = corpus / "index.json"
    if not index.is_file():
        raise FileNotFoundError(f"corpus: no index.json in {str(corpus)!r}")
    with open(index) as f:
        data = json.load(f)
    if split not in ("train", "val", "test", "all"):
        raise ValueError(f"split: expected 'train', 'val', 'test' or 'all', got {split!r}")
    clips = [c for c in data.get("clips", []) if split == "all" or c.get("split") == split]
    if not clips:
        raise ValueError(f"corpus: no clips of split {split!r} in {str(index)!r}")
    return clips


def save_motion_pack(motions: list[Motion], path: str | Path) -> Path:
    """Write motions (one fps) to one compact ``.npz``: root positions float32, rotations float16.

    Keys: ``fps`` (), ``names`` (M,), ``lengths`` (M,), ``root_pos`` (F, 3), ``joint_quat``
    (F, 24, 4) w-x-y-z SMPL order (float16: about 5e-4 per component, renormalised on load),
    ``offsets`` (24, 3). About half the size of the same motions' ``.npz`` files.
    """
    if not motions:
        raise ValueError("motions: expected at least one Motion, got none")
    fps = motions[0].fps
    for i, m in enumerate(motions):
        if m.fps != fps:
            raise ValueError(f"motions[{i}]: expected {fps} fps like motions[0], got {m.fps}")
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path: expected a file name ending in .npz, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{path.name}")
    np.savez_compressed(tmp, fps=np.asarray(fps), names=np.asarray([m.name for m in motions]),
                        lengths=np.asarray([m.num_frames for m in motions], dtype=np.int64),
                        root_pos=np.concatenate([m.root_pos for m in motions]).astype(np.float32),
                        joint_quat=np.concatenate([m.joint_quat for m in motions]).astype(np.float16),
                        offsets=motions[0].offsets.astype(np.float32))
    tmp.replace(path)
    return path


def load_motion_pack(path: str | Path) -> list[Motion]:
    """The motions of a pack written by :func:`save_motion_pack`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no motion pack at {str(path)!r}")
    with np.load(path, allow_pickle=False) as z:
        for key in ("fps", "names", "lengths", "root_pos", "joint_quat"):
            if key not in z:
                raise ValueError(f"{path}: missing key {key!r}; expected a motion pack (save_motion_pack)")
        fps, names, lengths = float(z["fps"]), [str(n) for n in z["names"]], z["lengths"]
        root, quat = z["root_pos"].astype(np.float64), z["joint_quat"].astype(np.float64)
        offsets = z["offsets"].astype(np.float64) if "offsets" in z else np.array(skeleton.REST_OFFSETS)
    ends = np.cumsum(lengths)
    if ends[-1] != root.shape[0]:
        raise ValueError(f"{path}: lengths sum to {ends[-1]} frames but root_pos has {root.shape[0]}")
    return [Motion(fps, root[e - n:e], quat[e - n:e], offsets, name) for e, n, name in zip(ends, lengths, names)]


class MotionLibrary:
    """Reference motions on one device (see the module docstring).

    Args:
        motions: the clips, all at one fps, each at least 2 frames long.
        device: torch device of the tensors.
        offsets: rest offsets (24, 3) in SMPL order of the body the references are for (the
            simulated body's); the references' world positions are recomputed on it.
    """

    def __init__(self, motions: list[Motion], device: str | torch.device = "cpu",
                 offsets: np.ndarray = skeleton.REST_OFFSETS) -> None:
        if not motions:
            raise ValueError("motions: expected at least one Motion, got none")
        fps = float(motions[0].fps)
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise ValueError(f"motions[{i}]: expected a Motion, got {type(m).__name__}")
            if m.fps != fps:
                raise ValueError(f"motions[{i}]: expected {fps} fps like motions[0], got {m.fps}")
            if m.num_frames < 2:
                raise ValueError(f"motions[{i}] ({m.name!r}): expected at least 2 frames, got {m.num_frames}")
        self.fps = fps
        self.device = torch.device(device)
        self.names = [m.name for m in motions]
        lengths = np.array([m.num_frames for m in motions], dtype=np.int64)
        self._offsets = np.array(offsets, dtype=np.float64)
        if self.device.type == "cuda":  # computed on the device
            self.data = ReferenceFrames(**_reference_tensors(motions, lengths, fps, offsets, self.device))
        else:
            self.data = ReferenceFrames(**{
                k: torch.as_tensor(v, dtype=torch.float32, device=self.device)
                for k, v in _reference_arrays(motions, lengths, fps, offsets).items()
            })
        self.device = self.data.root_pos.device  # with its index ("cuda" -> "cuda:0")
        self.clip_length = torch.as_tensor(lengths, device=self.device)
        self.clip_offset = torch.as_tensor(np.concatenate([[0], np.cumsum(lengths)[:-1]]), device=self.device)
        # start frames: every frame with a successor; cumulative counts for sampling
        starts = lengths - 1
        self._start_cum = torch.as_tensor(np.cumsum(starts), device=self.device)
        self._num_starts = int(starts.sum())

    def refill(self, motions: list[Motion]) -> None:
        """Replace the clips by ``motions`` of the same number, lengths and fps, writing their
        reference data into this library's tensors in place (the tensors, and CUDA graphs that
        read them, stay valid); the values are those a new library of ``motions`` would hold."""
        lengths = [m.num_frames for m in motions] if isinstance(motions, (list, tuple)) else None
        if lengths != self.clip_length.tolist():
            raise ValueError(f"motions: expected {self.num_clips} motions of lengths {self.clip_length.tolist()}, "
                             f"got {lengths if lengths is not None else type(motions).__name__}")
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise ValueError(f"motions[{i}]: expected a Motion, got {type(m).__name__}")
            if m.fps != self.fps:
                raise ValueError(f"motions[{i}]: expected {self.fps} fps, got {m.fps}")
        L = np.array(lengths, dtype=np.int64)
        if self.device.type == "cuda":
            arrays = _reference_tensors(motions, L, self.fps, self._offsets, self.device)
        else:
            arrays = {k: torch.as_tensor(v, dtype=torch.float32)
                      for k, v in _reference_arrays(motions, L, self.fps, self._offsets).items()}
        for k, v in arrays.items():
            getattr(self.data, k).copy_(v)
        self.names = [m.name for m in motions]

    @classmethod
    def from_corpus(cls, corpus: str | Path, split: str = "train", device: str | torch.device = "cpu",
                    offsets: np.ndarray = skeleton.REST_OFFSETS, max_clips: int | None = None) -> "MotionLibrary":
        """The library of one split of a corpus folder, or of a motion pack (see :func:`load_corpus_motions`)."""
        return cls(load_corpus_motions(corpus, split, max_clips), device, offsets)

    @property
    def num_clips(self) -> int:
        return int(self.clip_length.shape[0])

    @property
    def num_frames(self) -> int:
        """Frames in all clips together."""
        return int(self.data.root_pos.shape[0])

    def sample_starts(self, seed: int, env_ids: torch.Tensor, episode: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(clip ``[k]``, start frame ``[k]``) for envs ``env_ids`` ``[k]`` in episodes ``episode`` ``[k]``."""
        u = hash_uniform(seed, env_ids, episode, stream=1)
        j = (u.to(torch.float64) * self._num_starts).to(torch.int64).clamp_(0, self._num_starts - 1)
        clip = torch.searchsorted(self._start_cum, j, right=True)
        before = torch.where(clip > 0, self._start_cum[(clip - 1).clamp_min(0)], torch.zeros_like(j))
        return clip, j - before

    def start_segments(self, segment_frames: int) -> "StartSegments":
        """The library's start frames cut into segments of ``segment_frames`` consecutive start
        frames per clip (each clip's last segment may be shorter): the units of failure-weighted
        episode sampling (:class:`StartSegments`)."""
        if not (isinstance(segment_frames, (int, np.integer)) and not isinstance(segment_frames, bool) and segment_frames >= 1):
            raise ValueError(f"segment_frames: expected a positive integer, got {segment_frames!r}")
        L = int(segment_frames)
        starts = (self.clip_length - 1).cpu().numpy()
        per_clip = (starts + L - 1) // L
        clip = np.repeat(np.arange(len(starts)), per_clip)
        index = np.arange(int(per_clip.sum())) - np.repeat(np.cumsum(per_clip) - per_clip, per_clip)
        first = index * L
        count = np.minimum(L, starts[clip] - first)
        offset = np.concatenate([[0], np.cumsum(per_clip)[:-1]])
        dev = self.device
        return StartSegments(segment_frames=L, clip=torch.as_tensor(clip, device=dev),
                             first=torch.as_tensor(first, device=dev), count=torch.as_tensor(count, device=dev),
                             clip_offset=torch.as_tensor(offset, device=dev))

    def global_frame(self, clip: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
        """Global frame index ``[k]`` of (clip, frame), frames clamped to the clip's last."""
        f = torch.minimum(frame, self.clip_length[clip] - 1).clamp_min(0)
        return self.clip_offset[clip] + f

    def frames(self, clip: torch.Tensor, frame: torch.Tensor) -> ReferenceFrames:
        """Reference data of (clip ``[k]``, frame ``[k]``); frames past a clip's end give its last."""
        return self.data.index(self.global_frame(clip, frame))
