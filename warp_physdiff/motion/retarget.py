"""Retargeting source skeletons (Bandai-Namco BVH, DeepMimic) onto the SMPL skeleton.

The way through
---------------
1. The source's world joint positions (Z up, metres) come from its own forward kinematics.
2. They are scaled about the origin by ``SMPL leg length / source leg length`` (hip-knee-ankle,
   median over frames).
3. A 22-joint SMPL target is built: *mapped* SMPL joints take their source joint's position;
   *free* SMPL joints (no source twin) are placed from the source: the pelvis from the hips'
   frame, Spine1-3 at SMPL's arc-length fractions along the source's spine polyline (pelvis ->
   source spine joints -> neck), and a few (DeepMimic toes, head and collars) from the
   orientation of a source body times SMPL's rest offset.
4. :func:`warp_physdiff.motion.ik.ik_from_joints` solves the rotations analytically (every SMPL
   bone along its source bone); Adam iterations then pull the mapped leg joints onto their
   source positions (feet contacts matter most for physics) while the upper body is held near
   the analytic solution and a smoothness term acts over time, see :class:`RetargetConfig`.
   The upper body keeps the source's bone directions rather than its positions: the two
   skeletons' proportions differ (Bandai-Namco's torso is ~14 cm shorter than SMPL's at equal
   leg length), and matching positions there would bend the spine.
5. The motion is placed with its lowest body point (the collision geometry of
   :func:`warp_physdiff.body.geometry.default_geoms`) on the ground z = 0, moved so that frame 0
   has its pelvis above the origin facing +X.

The per-joint position error over the mapped joints (after scaling) is returned with the motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..body import skeleton
from ..body.geometry import GeomType, default_geoms
from . import ik as ik_mod
from . import ops
from . import rotations as rot
from .motion import Motion, check_finite

__all__ = [
    "RetargetMap",
    "RetargetConfig",
    "RetargetResult",
    "BANDAI_MAP",
    "DEEPMIMIC_MAP",
    "retarget",
    "lowest_point",
    "smpl_leg_length",
    "retarget_bvh_file",
    "retarget_deepmimic_file",
]

_N = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}
_LEG_JOINTS = ("L_Hip", "R_Hip", "L_Knee", "R_Knee", "L_Ankle", "R_Ankle", "L_Foot", "R_Foot")
_LEG_BODIES = ("Pelvis",) + _LEG_JOINTS
"""The bodies of the legs (thighs, shins, feet, toes) and the pelvis, whose geometry the
"feet" placement lets touch the ground as the source's legs do."""


@dataclass(frozen=True)
class RetargetMap:
    """How a source skeleton's joints correspond to SMPL's.

    Attributes:
        name: the source's name.
        joints: SMPL joint name -> source joint name, for the mapped joints.
        spine: source joints between the hips and the neck, bottom to top (the polyline on which
            SMPL's Spine1-3 are placed).
        oriented: SMPL joint name -> (source body name, SMPL anchor joint name): the joint is placed
            at the anchor's target plus the source body's world rotation times SMPL's rest
            offset from the anchor (for sources whose bodies are parallel to the world at rest).
        leg: (hip, knee, ankle) source names of one leg, for the scale.
    """

    name: str
    joints: dict[str, str]
    spine: tuple[str, ...]
    oriented: dict[str, tuple[str, str]] = field(default_factory=dict)
    leg: tuple[str, str, str] = ("", "", "")

    def required(self) -> list[str]:
        """Every source joint name the map reads."""
        names = list(self.joints.values()) + list(self.spine) + [b for b, _ in self.oriented.values()]
        names += list(self.leg)
        return list(dict.fromkeys(names))

    def free_joints(self) -> list[str]:
        """SMPL joints (of the first 22) without a source twin."""
        return [n for n in skeleton.SMPL_JOINT_NAMES[:skeleton.HUMANML3D_NUM_JOINTS] if n not in self.joints]


BANDAI_MAP = RetargetMap(
    name="bandai-namco",
    joints={
        "L_Hip": "UpperLeg_L", "R_Hip": "UpperLeg_R", "L_Knee": "LowerLeg_L", "R_Knee": "LowerLeg_R",
        "L_Ankle": "Foot_L", "R_Ankle": "Foot_R", "L_Foot": "Toes_L", "R_Foot": "Toes_R",
        "Neck": "Neck", "Head": "Head", "L_Collar": "Shoulder_L", "R_Collar": "Shoulder_R",
        "L_Shoulder": "UpperArm_L", "R_Shoulder": "UpperArm_R", "L_Elbow": "LowerArm_L",
        "R_Elbow": "LowerArm_R", "L_Wrist": "Hand_L", "R_Wrist": "Hand_R",
    },
    spine=("Spine", "Chest"),
    leg=("UpperLeg_L", "LowerLeg_L", "Foot_L"),
)
"""Bandai-Namco's actor skeleton (Hips > Spine > Chest > Neck > Head; Chest > Shoulder > UpperArm >
LowerArm > Hand; Hips > UpperLeg > LowerLeg > Foot > Toes).  Free: Pelvis, Spine1-3."""

DEEPMIMIC_MAP = RetargetMap(
    name="deepmimic",
    joints={
        "L_Hip": "left_hip", "R_Hip": "right_hip", "L_Knee": "left_knee", "R_Knee": "right_knee",
        "L_Ankle": "left_ankle", "R_Ankle": "right_ankle", "Neck": "neck",
        "L_Shoulder": "left_shoulder", "R_Shoulder": "right_shoulder", "L_Elbow": "left_elbow",
        "R_Elbow": "right_elbow", "L_Wrist": "left_wrist", "R_Wrist": "right_wrist",
    },
    spine=("chest",),
    oriented={
        "L_Foot": ("left_ankle", "L_Ankle"), "R_Foot": ("right_ankle", "R_Ankle"),
        "Head": ("neck", "Neck"), "L_Collar": ("chest", "Spine3"), "R_Collar": ("chest", "Spine3"),
    },
    leg=("left_hip", "left_knee", "left_ankle"),
)
"""DeepMimic's humanoid3d (root > chest > neck; chest > shoulder > elbow > wrist; root > hip > knee >
ankle).  Free: Pelvis, Spine1-3; placed from body orientations: toes, head, collars."""


@dataclass
class RetargetConfig:
    """Settings of :func:`retarget`."""

    iterations: int = 0
    """Adam iterations after the analytic IK (0 = analytic only; 40 takes the Bandai-Namco leg
    error from 12.6 to 7.1 mm at ~45 ms per iteration for 45 frames on one core)."""
    learning_rate: float = 0.002
    """Adam step on the rotation-vector corrections [rad] and root shift [m]."""
    hold_weight: float = 0.1
    """Weight holding the upper body (and free joints) at the analytic solution; the mapped leg
    joints (hips, knees, ankles, toes) weigh 1 towards their source positions."""
    smooth_weight: float = 0.1
    """Weight of the squared second time difference of the joint positions."""
    follow: str = "legs"
    """:attr:`warp_physdiff.motion.ik.IKConfig.follow`: legs aim at the source's joint positions,
    the upper body keeps the source's bone directions."""
    ground_percentile: float = 10.0
    """Percentile over frames of the lowest body point that is put at z = 0."""
    ground: str = "clip"
    """How the clip is placed vertically. "clip": one shift putting the ``ground_percentile`` of
    the lowest body point at z = 0 (the corpus's build, the default). "feet": one shift putting
    the median of the feet's lowest point at z = 0 over the frames where the source stands on its
    feet (its mapped ankle and toe joints lowest of its joints, within ``stance_height`` of
    their 10th percentile),
    plus a per-frame lift, widened and smoothed over ``lift_window_s``, that keeps the upper body
    (torso, head, arms, hands) above the ground: for clips that also rest on hands or back, whose
    synthesised SMPL parts (hands beyond the mapped wrists) reach lower than the source's.
    Without stance frames "feet" falls back to "clip"."""
    stance_height: float = 0.03
    """"feet": a source frame is a stance frame when its lowest foot joint is at most this far
    above the clip's 10th percentile of lowest-foot-joint heights [m, SMPL scale]."""
    lift_window_s: float = 0.2
    """"feet": half width of the window the per-frame lift is widened and smoothed over [s]."""
    chunk_frames: int = 2000
    """Frames solved at once by the optimiser (longer clips are solved in overlapping chunks)."""

    def __post_init__(self) -> None:
        if self.ground not in ("clip", "feet"):
            raise ValueError(f"RetargetConfig.ground: expected 'clip' or 'feet', got {self.ground!r}")
        if not self.stance_height > 0:
            raise ValueError(f"RetargetConfig.stance_height: expected a positive height [m], got {self.stance_height!r}")
        if not self.lift_window_s >= 0:
            raise ValueError(f"RetargetConfig.lift_window_s: expected a non-negative time [s], got {self.lift_window_s!r}")


@dataclass
class RetargetResult:
    """A retargeted motion and its error.

    Attributes:
        motion: the SMPL motion (Z up, ground at z = 0, frame 0 facing +X).
        joint_error: (T, K) distance [m] of each mapped SMPL joint from its scaled source joint.
        mapped: names of the K mapped SMPL joints, in the columns' order.
        scale: the scale applied to the source.
        bone_angle_error: (T, B) angle [rad] between each SMPL bone whose two joints are mapped
            and the source bone between their twins (independent of the skeletons' proportions).
        bones: names ``"parent-child"`` of the B bones.
    """

    motion: Motion
    joint_error: np.ndarray
    mapped: list[str]
    scale: float
    bone_angle_error: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    bones: list[str] = field(default_factory=list)


def smpl_leg_length(offsets=skeleton.REST_OFFSETS) -> float:
    """Hip-knee plus knee-ankle rest length of SMPL's left leg [m]."""
    off = np.asarray(offsets)
    return float(np.linalg.norm(off[_N["L_Knee"]]) + np.linalg.norm(off[_N["L_Ankle"]]))


def _frame(lat, up):
    """Rotation matrices (T, 3, 3) with Y along ``lat`` and Z close to ``up``."""
    y = lat / np.linalg.norm(lat, axis=-1, keepdims=True).clip(1e-9)
    z = up - (up * y).sum(-1, keepdims=True) * y
    z = z / np.linalg.norm(z, axis=-1, keepdims=True).clip(1e-9)
    x = np.cross(y, z)
    return np.stack([x, y, z], -1)


def _along_polyline(points, fractions):
    """Points at arc-length ``fractions`` (K,) along polylines ``points`` (T, M, 3) -> (T, K, 3)."""
    seg = np.linalg.norm(np.diff(points, axis=1), axis=-1)  # (T, M-1)
    cum = np.concatenate([np.zeros((points.shape[0], 1)), np.cumsum(seg, 1)], 1)
    total = cum[:, -1:].clip(1e-9)
    out = []
    for f in fractions:
        s = f * total  # (T, 1)
        k = np.clip((cum[:, 1:] < s).sum(1), 0, seg.shape[1] - 1)
        t = ((s[:, 0] - cum[np.arange(len(k)), k]) / seg[np.arange(len(k)), k].clip(1e-9)).clip(0, 1)
        a = points[np.arange(len(k)), k]
        b = points[np.arange(len(k)), k + 1]
        out.append(a + t[:, None] * (b - a))
    return np.stack(out, 1)


def _targets(src_pos, src_rot, names, rmap: RetargetMap, offsets):
    """Targets (T, 22, 3) and a mask (22,) of mapped joints, from scaled source positions."""
    idx = {n: i for i, n in enumerate(names)}
    T = src_pos.shape[0]
    tgt = np.zeros((T, skeleton.HUMANML3D_NUM_JOINTS, 3))
    mapped = np.zeros(skeleton.HUMANML3D_NUM_JOINTS, dtype=bool)
    for smpl_name, src_name in rmap.joints.items():
        tgt[:, _N[smpl_name]] = src_pos[:, idx[src_name]]
        mapped[_N[smpl_name]] = True
    off = np.asarray(offsets)
    rest = skeleton.rest_joint_positions(off)
    # pelvis from the hips' frame
    lh, rh = tgt[:, _N["L_Hip"]], tgt[:, _N["R_Hip"]]
    mid = 0.5 * (lh + rh)
    spine_pts = np.stack([src_pos[:, idx[n]] for n in rmap.spine], 1)
    Rp = _frame(lh - rh, spine_pts[:, 0] - mid)
    rest_mid = 0.5 * (rest[_N["L_Hip"]] + rest[_N["R_Hip"]])
    tgt[:, _N["Pelvis"]] = mid + np.einsum("tab,b->ta", Rp, rest[_N["Pelvis"]] - rest_mid)
    # Spine1-3 along the source spine
    chain = [_N[n] for n in ("Spine1", "Spine2", "Spine3", "Neck")]
    lengths = np.linalg.norm(off[chain], axis=-1)
    fractions = np.cumsum(lengths)[:-1] / lengths.sum()
    poly = np.concatenate([tgt[:, None, _N["Pelvis"]], spine_pts, tgt[:, None, _N["Neck"]]], 1)
    sp = _along_polyline(poly, fractions)
    for k, n in enumerate(("Spine1", "Spine2", "Spine3")):
        tgt[:, _N[n]] = sp[:, k]
    for smpl_name, (body, anchor) in rmap.oriented.items():
        rel = rest[_N[smpl_name]] - rest[_N[anchor]]
        tgt[:, _N[smpl_name]] = tgt[:, _N[anchor]] + np.einsum("tab,b->ta", src_rot[:, idx[body]], rel)
    return tgt, mapped


def lowest_point(motion: Motion, geoms=None) -> np.ndarray:
    """Height [m] of the lowest point of the collision geometry in every frame, shape (T,)."""
    geoms = default_geoms() if geoms is None else geoms
    joints, gq = motion.joints, motion.global_quat
    low = np.full(motion.num_frames, np.inf)
    for g in geoms:
        R = rot.quat_to_matrix(rot.quat_mul(gq[:, g.body], g.quat))  # (T, 3, 3) geom frame in world
        c = joints[:, g.body] + rot.quat_rotate(gq[:, g.body], np.broadcast_to(g.pos, (motion.num_frames, 3)))
        if g.type == GeomType.SPHERE:
            z = c[:, 2] - g.size[0]
        elif g.type == GeomType.CAPSULE:
            z = c[:, 2] - np.abs(R[:, 2, 2]) * g.size[1] - g.size[0]
        else:
            z = c[:, 2] - np.abs(R[:, 2, :]) @ g.size
        low = np.minimum(low, z)
    return low


def _ground_shift(motion: Motion, src_pos: np.ndarray, names: list[str], rmap: RetargetMap,
                  cfg: RetargetConfig) -> np.ndarray | float:
    """The vertical shift [m] of :attr:`RetargetConfig.ground`, a constant or one per frame (T,).
    ``src_pos``: the scaled source joints (T, J, 3), its ground at z = 0."""
    low = lowest_point(motion)
    clip_shift = -float(np.percentile(low, cfg.ground_percentile))
    if cfg.ground == "clip":
        return clip_shift
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    foot = [names.index(rmap.joints[j]) for j in ("L_Ankle", "R_Ankle", "L_Foot", "R_Foot") if j in rmap.joints]
    mapped = {names.index(n) for n in list(rmap.joints.values()) + list(rmap.spine) if n in names}
    others = sorted(mapped - set(foot))  # the source's other mapped joints (not a root marker on the floor)
    src_foot = src_pos[:, foot, 2].min(1)
    stance = (src_foot <= src_pos[:, others, 2].min(1)) & (
        src_foot <= np.percentile(src_foot, 10.0) + cfg.stance_height)
    if not stance.any():
        return clip_shift
    geoms = default_geoms()
    name = [skeleton.SMPL_JOINT_NAMES[g.body] for g in geoms]
    feet = [g for g, n in zip(geoms, name) if n in ("L_Ankle", "L_Foot", "R_Ankle", "R_Foot")]
    upper = [g for g, n in zip(geoms, name) if n not in _LEG_BODIES]  # torso, head, arms, hands
    shift = -float(np.median(lowest_point(motion, feet)[stance]))
    w = max(1, int(round(cfg.lift_window_s * motion.fps)))
    lift = np.maximum(0.0, -(lowest_point(motion, upper) + shift))
    lift = uniform_filter1d(maximum_filter1d(lift, 2 * w + 1, mode="nearest"), 2 * w + 1, mode="nearest")
    return shift + lift


def retarget(src_pos, src_rot, names, fps: float, rmap: RetargetMap, config: RetargetConfig | None = None,
             offsets=skeleton.REST_OFFSETS, name: str = "", meta: dict | None = None) -> RetargetResult:
    """Retarget a source motion onto the SMPL skeleton.

    Args:
        src_pos: (T, J, 3) source world joint positions, Z up, metres.
        src_rot: (T, J, 3, 3) source world body rotations (used for ``rmap.oriented`` only).
        names: the J source joint names.
        fps: frame rate of the source (and of the result).
        rmap: the joint correspondence (:data:`BANDAI_MAP`, :data:`DEEPMIMIC_MAP` or your own).

    Raises:
        ValueError: naming the source joints the map needs that the skeleton lacks.
    """
    cfg = config or RetargetConfig()
    names = list(names)
    missing = [n for n in rmap.required() if n not in names]
    if missing:
        raise ValueError(f"names: the source skeleton lacks joint(s) {', '.join(missing)} needed by the "
                         f"{rmap.name} joint map")
    src_pos = np.asarray(src_pos, dtype=np.float64)
    if src_pos.ndim != 3 or src_pos.shape[1:] != (len(names), 3):
        raise ValueError(f"src_pos: expected shape (T, {len(names)}, 3), got {src_pos.shape}")
    check_finite("src_pos", src_pos)
    idx = {n: i for i, n in enumerate(names)}
    h, k, a = (idx[n] for n in rmap.leg)
    src_leg = np.median(np.linalg.norm(src_pos[:, k] - src_pos[:, h], axis=-1)
                        + np.linalg.norm(src_pos[:, a] - src_pos[:, k], axis=-1))
    if not src_leg > 1e-6:
        raise ValueError(f"src_pos: the source leg ({', '.join(rmap.leg)}) has zero length")
    scale = smpl_leg_length(offsets) / float(src_leg)
    pos = src_pos * scale
    tgt, mapped = _targets(pos, np.asarray(src_rot, dtype=np.float64), names, rmap, offsets)

    root, quat = ik_mod.ik_from_joints(tgt, offsets, ik_mod.IKConfig(follow=cfg.follow))
    if cfg.iterations > 0:
        legs = np.zeros(skeleton.HUMANML3D_NUM_JOINTS, dtype=bool)
        legs[[_N[n] for n in _LEG_JOINTS]] = True
        legs &= mapped
        analytic = Motion(fps, root, quat, offsets).joints[:, :skeleton.HUMANML3D_NUM_JOINTS]
        goal = np.where(legs[None, :, None], tgt, analytic)
        w = np.where(legs, 1.0, cfg.hold_weight)
        T = tgt.shape[0]
        step = max(cfg.chunk_frames, 16)
        out_r, out_q = root.copy(), quat.copy()
        for s in range(0, T, step):
            lo, hi = max(0, s - 8), min(T, s + step + 8)
            r_t, q_t = ik_mod.refine_ik(torch.as_tensor(root[lo:hi]), torch.as_tensor(quat[lo:hi]),
                                        torch.as_tensor(goal[lo:hi]), w, cfg.iterations, cfg.learning_rate,
                                        offsets, smooth_weight=cfg.smooth_weight)
            out_r[s:min(T, s + step)] = r_t.numpy()[s - lo:s - lo + min(T, s + step) - s]
            out_q[s:min(T, s + step)] = q_t.numpy()[s - lo:s - lo + min(T, s + step) - s]
        root, quat = out_r, rot.quat_continuous(out_q)
    motion = Motion(fps, root, quat, offsets, name, dict(meta or {}))
    J = motion.joints[:, :skeleton.HUMANML3D_NUM_JOINTS]
    err = np.linalg.norm(J[:, mapped] - tgt[:, mapped], axis=-1)
    bones = [(skeleton.SMPL_PARENTS[c], c) for c in range(1, skeleton.HUMANML3D_NUM_JOINTS)
             if mapped[c] and mapped[skeleton.SMPL_PARENTS[c]]]
    angles = []
    for p, c in bones:
        a, b = J[:, c] - J[:, p], tgt[:, c] - tgt[:, p]
        cos = (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)).clip(1e-12)
        angles.append(np.arccos(np.clip(cos, -1.0, 1.0)))
    bone_err = np.stack(angles, -1) if angles else np.zeros((J.shape[0], 0))
    bone_names = [f"{skeleton.SMPL_JOINT_NAMES[p]}-{skeleton.SMPL_JOINT_NAMES[c]}" for p, c in bones]
    motion = ops.normalize_heading(motion)
    root2 = motion.root_pos.copy()
    root2[:, 2] += _ground_shift(motion, pos, names, rmap, cfg)
    motion = Motion(fps, root2, motion.joint_quat, motion.offsets, name, dict(meta or {}))
    mapped_names = [skeleton.SMPL_JOINT_NAMES[i] for i in np.nonzero(mapped)[0]]
    return RetargetResult(motion, err, mapped_names, scale, bone_err, bone_names)


def retarget_bvh_file(path, rmap: RetargetMap = BANDAI_MAP, scale: float = 0.01, up: str = "y",
                      fps: float | None = 30.0, config: RetargetConfig | None = None) -> RetargetResult:
    """Read a BVH file and retarget it onto SMPL (resampled to ``fps``; None keeps the file's rate).

    ``scale`` is metres per file unit (Bandai-Namco: centimetres, 0.01), ``up`` the file's up axis.
    """
    from . import bvh as bvh_mod

    b = bvh_mod.read_bvh(path)
    pos, R = b.world_joints(scale, up)
    res = retarget(pos, R, b.names, b.fps, rmap, config, name=Path(path).stem)
    if fps is not None and abs(res.motion.fps - fps) > 1e-6:
        res.motion = ops.resample(res.motion, fps)
    return res


def retarget_deepmimic_file(path, character_path, fps: float = 30.0, loop_seconds: float = 0.0,
                            config: RetargetConfig | None = None) -> RetargetResult:
    """Read a DeepMimic clip (with its character file), resample it to ``fps`` by its frame times
    and retarget it onto SMPL; a ``"Loop": "wrap"`` clip is looped to at least ``loop_seconds``."""
    from . import deepmimic as dm

    ch = dm.read_character(character_path)
    clip = dm.read_clip(path, ch).resampled(fps)
    pos, R = clip.world_joints()
    res = retarget(pos, R, ch.names, fps, DEEPMIMIC_MAP, config, name=clip.name)
    if clip.loop and loop_seconds > 0:
        res.motion = ops.loop_to_duration(res.motion, loop_seconds)
    return res
