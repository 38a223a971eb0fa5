"""The humanoid's static description: :class:`BodySpec`, built from :class:`BodyParams`.

A :class:`BodySpec` is plain numpy data in **SMPL order** (see :mod:`.skeleton`): the simulator's
``Model`` and the MJCF exporter permute it to depth-first order. Z up, metres, kilograms, seconds.

Actuation defaults (one table, :data:`JOINT_DEFAULTS`)
------------------------------------------------------
PD gains kp [N m/rad] / kd [N m s/rad] and torque limits [N m] are PHC's IsaacGym values
(``GAINS_PHC``, restated in ``PHYSDIFF.md``) made left/right symmetric; armature 0.02 kg m^2 on
every actuated axis. PHC gives no torque limit for collars and shoulders; we use 250 N m (ours).
Joint ranges are PHC's per-axis hinge ranges, mapped to our axes (PHC's Y-up hinge x/y/z become
our Y/Z/X). See ``docs/body.md`` for how the simulator applies them to its ball joints.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from . import skeleton
from .geometry import Geom, GeomType, default_geoms, geom_mass_inertia
from ..motion import rotations as rot

__all__ = ["JOINT_DEFAULTS", "DEFAULT_ARMATURE", "BodyParams", "BodySpec", "build_body", "default_body",
           "scale_for_height"]

# name: (kp, kd, torque limit, per-axis range in degrees about our (X, Y, Z) axes)
# PHC's hinge axes are Y-up (x, y, z); ours are (X, Y, Z) = (z_yup, x_yup, y_yup).
_R90 = ((-90, 90), (-90, 90), (-90, 90))
_R60 = ((-60, 60), (-60, 60), (-60, 60))
_R180 = ((-180, 180), (-180, 180), (-180, 180))
JOINT_DEFAULTS: dict[str, tuple[float, float, float, tuple]] = {
    "Pelvis": (0.0, 0.0, 0.0, _R180),  # free root: not actuated
    "L_Hip": (800.0, 80.0, 500.0, _R90),
    "R_Hip": (800.0, 80.0, 500.0, _R90),
    "Spine1": (1000.0, 100.0, 500.0, _R60),
    "L_Knee": (800.0, 80.0, 500.0, ((-5.625, 5.625), (-180, 180), (-5.625, 5.625))),
    "R_Knee": (800.0, 80.0, 500.0, ((-5.625, 5.625), (-180, 180), (-5.625, 5.625))),
    "Spine2": (1000.0, 100.0, 500.0, _R60),
    "L_Ankle": (800.0, 80.0, 500.0, _R90),
    "R_Ankle": (800.0, 80.0, 500.0, _R90),
    "Spine3": (1000.0, 100.0, 500.0, _R60),
    "L_Foot": (500.0, 50.0, 500.0, ((-45, 45), (-90, 90), (-45, 45))),
    "R_Foot": (500.0, 50.0, 500.0, ((-45, 45), (-90, 90), (-45, 45))),
    "Neck": (500.0, 50.0, 250.0, _R180),
    "L_Collar": (500.0, 50.0, 250.0, _R180),
    "R_Collar": (500.0, 50.0, 250.0, _R180),
    "Head": (500.0, 50.0, 250.0, _R90),
    "L_Shoulder": (500.0, 50.0, 250.0, _R180),
    "R_Shoulder": (500.0, 50.0, 250.0, _R180),
    "L_Elbow": (500.0, 50.0, 150.0, _R180),
    "R_Elbow": (500.0, 50.0, 150.0, _R180),
    "L_Wrist": (300.0, 30.0, 150.0, _R180),
    "R_Wrist": (300.0, 30.0, 150.0, _R180),
    "L_Hand": (300.0, 30.0, 150.0, _R180),
    "R_Hand": (300.0, 30.0, 150.0, _R180),
}
"""Per-joint actuation defaults: (kp, kd, torque limit, per-axis range [deg]) by SMPL name."""

DEFAULT_ARMATURE = 0.02
"""Armature on every actuated axis [kg m^2] (PHC's IsaacGym value)."""


@dataclass(frozen=True)
class BodyParams:
    """What a user can change about the default humanoid.

    Attributes:
        scale: uniform scale of every length (height); masses scale with its cube.
        segment_scale: extra scale per SMPL joint name applied to that joint's rest offset (the
            segment from its parent) and to the geometry of its parent body along that segment,
            e.g. ``{"L_Knee": 1.1, "R_Knee": 1.1}`` lengthens both thighs by 10%.
        density_scale: multiplies every geom density (total mass).
        friction: Coulomb friction coefficient of every geom against the ground.
        joint_damping: passive joint damping on every actuated axis [N m s/rad].
        armature: armature on every actuated axis [kg m^2].
        kp_scale: multiplies every PD stiffness of :data:`JOINT_DEFAULTS`.
        kd_scale: multiplies every PD damping of :data:`JOINT_DEFAULTS`.
    """

    scale: float = 1.0
    segment_scale: dict[str, float] = field(default_factory=dict)
    density_scale: float = 1.0
    friction: float = 1.0
    joint_damping: float = 0.0
    armature: float = DEFAULT_ARMATURE
    kp_scale: float = 1.0
    kd_scale: float = 1.0


@dataclass(frozen=True)
class BodySpec:
    """A humanoid: kinematic tree, inertia, geometry and actuation, SMPL order, Z up, SI units.

    Attributes:
        names: body (joint) names, (24,).
        parents: parent index of each body, -1 for the root, (24,).
        offsets: joint position in the parent body's frame [m], (24, 3); row 0 unused.
        mass: body masses [kg], (24,).
        com: centre of mass in the body frame [m], (24, 3).
        inertia: inertia tensor about the centre of mass, body frame [kg m^2], (24, 3, 3).
        geoms: collision shapes (their ``body`` fields are SMPL indices).
        kp: PD stiffness per body's joint [N m/rad], (24,); 0 for the root.
        kd: PD damping [N m s/rad], (24,).
        torque_limit: per-axis torque limit [N m], (24,).
        joint_range: per-axis joint range [rad] about the body's X, Y, Z axes, (24, 3, 2).
        armature: per-axis armature [kg m^2], (24,); 0 for the root.
        damping: passive joint damping [N m s/rad], (24,); 0 for the root.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    geoms: tuple[Geom, ...]
    kp: np.ndarray
    kd: np.ndarray
    torque_limit: np.ndarray
    joint_range: np.ndarray
    armature: np.ndarray
    damping: np.ndarray

    @property
    def num_bodies(self) -> int:
        return len(self.names)

    @property
    def total_mass(self) -> float:
        return float(self.mass.sum())

    def rest_joint_positions(self) -> np.ndarray:
        """Rest-pose world joint positions with the pelvis at the origin, (24, 3) [m]."""
        return skeleton.rest_joint_positions(self.offsets)

    def lowest_rest_point(self) -> float:
        """Height [m] of the lowest geometry point below the pelvis in the rest pose (negative)."""
        pos = self.rest_joint_positions()
        low = np.inf
        for g in self.geoms:
            c = pos[g.body] + g.pos
            low = min(low, c[2] - geom_extent_z(g))
        return float(low)

    def highest_rest_point(self) -> float:
        """Height [m] of the highest geometry point above the pelvis in the rest pose."""
        pos = self.rest_joint_positions()
        return float(max(pos[g.body][2] + g.pos[2] + geom_extent_z(g) for g in self.geoms))

    def standing_height(self) -> float:
        """Height [m] of the rest pose from the lowest to the highest geometry point (soles to crown)."""
        return self.highest_rest_point() - self.lowest_rest_point()


def geom_extent_z(g: Geom) -> float:
    """Half height along world Z of a geom whose body frame is world aligned [m]."""
    R = rot.quat_to_matrix(np.asarray(g.quat, dtype=np.float64))
    if g.type == GeomType.SPHERE:
        return float(g.size[0])
    if g.type == GeomType.CAPSULE:
        return float(g.size[0] + abs(R[2, 2]) * g.size[1])
    return float(np.abs(R[2, :]) @ g.size)


def _inertia_from_geoms(geoms: list[Geom], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mass = np.zeros(n)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    parts: list[list[tuple[float, np.ndarray, np.ndarray]]] = [[] for _ in range(n)]
    for g in geoms:
        m, I_local = geom_mass_inertia(g)
        R = rot.quat_to_matrix(np.asarray(g.quat, dtype=np.float64))
        parts[g.body].append((m, np.asarray(g.pos, dtype=np.float64), R @ I_local @ R.T))
    for b in range(n):
        if not parts[b]:
            raise ValueError(f"geoms: body {b} has no geometry, so no mass")
        mb = sum(p[0] for p in parts[b])
        c = sum(p[0] * p[1] for p in parts[b]) / mb
        I = np.zeros((3, 3))
        for m, p, Ic in parts[b]:
            d = p - c
            I += Ic + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
        mass[b], com[b], inertia[b] = mb, c, I
    return mass, com, inertia


def build_body(params: BodyParams | None = None, offsets: np.ndarray | None = None,
               geoms: list[Geom] | None = None) -> BodySpec:
    """Build a :class:`BodySpec` from :class:`BodyParams` (defaults: the SMPL mean shape).

    ``offsets`` (24, 3) and ``geoms`` override the default skeleton and geometry before the
    parameters' scales are applied (used for bodies made from a user's SMPL model file).
    """
    p = params or BodyParams()
    if not (np.isfinite(p.scale) and p.scale > 0):
        raise ValueError(f"BodyParams.scale: expected a positive number, got {p.scale!r}")
    if not (np.isfinite(p.density_scale) and p.density_scale > 0):
        raise ValueError(f"BodyParams.density_scale: expected a positive number, got {p.density_scale!r}")
    # zero gains are valid: an unactuated (passive) body
    for field_name in ("kp_scale", "kd_scale", "friction", "joint_damping", "armature"):
        v = getattr(p, field_name)
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"BodyParams.{field_name}: expected a number >= 0, got {v!r}")
    names = skeleton.SMPL_JOINT_NAMES
    for key, s in p.segment_scale.items():
        if key not in names or key == "Pelvis":
            raise ValueError(f"BodyParams.segment_scale: unknown joint {key!r}; expected one of {names[1:]}")
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"BodyParams.segment_scale[{key!r}]: expected a positive number, got {s!r}")
    off = np.array(skeleton.REST_OFFSETS if offsets is None else offsets, dtype=np.float64)
    if off.shape != (24, 3):
        raise ValueError(f"offsets: expected shape (24, 3), got {off.shape}")
    gs = list(default_geoms() if geoms is None else geoms)
    # per-segment scale: the child's offset and the parent's geometry along that segment
    for key, s in p.segment_scale.items():
        j = names.index(key)
        parent = skeleton.SMPL_PARENTS[j]
        off[j] *= s
        gs = [g if g.body != parent else _stretch_geom(g, off[j] / s, s) for g in gs]
    off *= p.scale
    gs = [
        Geom(g.body, g.type, g.size * p.scale, g.pos * p.scale, g.quat, g.density * p.density_scale, p.friction)
        for g in gs
    ]
    mass, com, inertia = _inertia_from_geoms(gs, len(names))
    kp = np.array([JOINT_DEFAULTS[n][0] for n in names]) * p.kp_scale
    kd = np.array([JOINT_DEFAULTS[n][1] for n in names]) * p.kd_scale
    tl = np.array([JOINT_DEFAULTS[n][2] for n in names])
    jr = np.deg2rad(np.array([JOINT_DEFAULTS[n][3] for n in names], dtype=np.float64))
    arm = np.full(len(names), p.armature)
    arm[0] = 0.0
    damp = np.full(len(names), p.joint_damping)
    damp[0] = 0.0
    return BodySpec(
        names=names,
        parents=np.array(skeleton.SMPL_PARENTS),
        offsets=off,
        mass=mass,
        com=com,
        inertia=inertia,
        geoms=tuple(gs),
        kp=kp,
        kd=kd,
        torque_limit=tl,
        joint_range=jr,
        armature=arm,
        damping=damp,
    )


def _stretch_geom(g: Geom, segment: np.ndarray, s: float) -> Geom:
    """Stretch a geom by factor ``s`` along ``segment`` (a direction in the body frame)."""
    n = np.linalg.norm(segment)
    if n < 1e-9:
        return g
    u = segment / n
    pos = g.pos + (s - 1.0) * np.dot(g.pos, u) * u
    if g.type == GeomType.CAPSULE:
        R = rot.quat_to_matrix(np.asarray(g.quat, dtype=np.float64))
        along = abs(float(R[:, 2] @ u))
        size = g.size.copy()
        size[1] = g.size[1] * (1.0 + (s - 1.0) * along)
        return replace(g, size=size, pos=pos)
    if g.type == GeomType.BOX:
        size = g.size * (1.0 + (s - 1.0) * np.abs(u))
        return replace(g, size=size, pos=pos)
    return replace(g, pos=pos)


@functools.lru_cache(maxsize=1)
def default_body() -> BodySpec:
    """The default humanoid (SMPL neutral mean shape, symmetric), built once."""
    return build_body()


def scale_for_height(height: float, params: BodyParams | None = None) -> float:
    """The :attr:`BodyParams.scale` that makes the body of ``params`` stand ``height`` metres tall.

    Standing height is :meth:`BodySpec.standing_height` (soles to crown in the rest pose); it is
    proportional to the scale, so ``replace(params, scale=scale_for_height(h, params))`` is exact.
    """
    if not (np.isfinite(height) and height > 0):
        raise ValueError(f"height: expected a positive number [m], got {height!r}")
    base = build_body(replace(params or BodyParams(), scale=1.0))
    return float(height) / base.standing_height()
