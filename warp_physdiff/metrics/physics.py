"""Physics metrics of motions: Penetrate, Float, Skate and Phys-Err (PhysDiff), in millimetres.

The metrics are computed on the humanoid's collision geometry (spheres, capsules and boxes of
:attr:`BodySpec.geoms`), placed by each frame's global body orientations and joint positions, at
20 fps (motions at other rates are resampled first). ``docs/metrics.md`` states every rule; in
short, per frame ``t`` with ``h_t`` the height of the lowest geometry point (analytic per shape):

* Penetrate_t = max(0, -h_t - tol)
* Float_t     = max(0,  h_t - tol), 0 in frames of a flight phase
* Skate_t     = mean horizontal displacement t -> t+1 of the foot joints (L_Ankle, L_Foot,
  R_Ankle, R_Foot) whose body is in ground contact (lowest point <= ``contact_height``) at
  both t and t+1; 0 when there is none

each averaged over all frames of a motion (Skate over its T - 1 frame pairs), with
``tol = 5 mm``; Phys-Err = Penetrate + Float + Skate. A flight phase (running, jumping) is a run
of airborne frames (``h_t > contact_height``) between two supported frames, at most
``max_flight_s`` long, over which the pelvis accelerates downwards by at least
``min_fall_accel`` (half of gravity): the body is falling, not hovering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import skeleton
from ..body.geometry import GeomType
from ..body.spec import BodySpec, default_body
from ..motion import rotations as rot
from ..motion.motion import Motion, check_finite

__all__ = [
    "FOOT_BODIES",
    "PhysicsMetricsConfig",
    "PhysicsMetrics",
    "geom_lowest_points",
    "body_lowest_points",
    "foot_contacts",
    "flight_frames",
    "physics_metrics_arrays",
    "physics_metrics",
]

_J = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}
FOOT_BODIES = (_J["L_Ankle"], _J["L_Foot"], _J["R_Ankle"], _J["R_Foot"])
"""SMPL indices of the foot bodies whose joints the Skate metric follows."""

GRAVITY = 9.81
"""Gravitational acceleration used by the free-fall test [m/s^2]."""


@dataclass(frozen=True)
class PhysicsMetricsConfig:
    """Rules of the physics metrics (``docs/metrics.md``).

    Attributes:
        fps: frame rate the metrics are computed at [Hz]; motions are resampled to it.
        tolerance: geometry-approximation tolerance taken off penetration and float depths [m].
        contact_height: a body is in ground contact when its lowest point is at most this high [m].
        exclude_flight: give Float 0 in the frames of flight phases.
        max_flight_s: longest airborne run that may count as a flight phase [s].
        min_fall_accel: least downward acceleration of the pelvis over an airborne run for it
            to count as a flight phase [m/s^2] (free fall is 9.81; half of it by default).
    """

    fps: float = 20.0
    tolerance: float = 0.005
    contact_height: float = 0.02
    exclude_flight: bool = True
    max_flight_s: float = 1.0
    min_fall_accel: float = 0.5 * GRAVITY

    def validate(self) -> None:
        for name in ("fps", "max_flight_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"PhysicsMetricsConfig.{name}: expected a positive number, got {v!r}")
        for name in ("tolerance", "contact_height"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"PhysicsMetricsConfig.{name}: expected a number >= 0 of metres, got {v!r}")
        if not np.isfinite(self.min_fall_accel):
            raise ValueError(f"PhysicsMetricsConfig.min_fall_accel: expected a finite number of m/s^2, got {self.min_fall_accel!r}")


@dataclass
class PhysicsMetrics:
    """Per-motion physics metrics [mm] (averages over frames; see ``docs/metrics.md``).

    Attributes:
        penetrate: (N,) mean penetration beyond the tolerance [mm].
        floating: (N,) mean float beyond the tolerance outside flight phases [mm] (the paper's Float).
        skate: (N,) mean horizontal foot-joint displacement while in contact [mm per frame pair].
        phys_err: (N,) penetrate + floating + skate [mm].
        float_all: (N,) Float with flight frames counted too [mm].
        flight_fraction: (N,) fraction of frames inside flight phases.
        contact_fraction: (N,) fraction of frame pairs with at least one foot in contact.
        num_frames: (N,) frames of each motion at the metrics' rate.
        skate_touching: (N,) the part of ``skate`` from feet whose body touches the ground (lowest
            point at most the tolerance, 5 mm) in both frames [mm]; the rest, ``skate -
            skate_touching``, is from feet in contact by the 2 cm rule but hovering above 5 mm
            (a low swing foot), the diagnosis of where a motion's Skate comes from.
    """

    penetrate: np.ndarray
    floating: np.ndarray
    skate: np.ndarray
    phys_err: np.ndarray
    float_all: np.ndarray
    flight_fraction: np.ndarray
    contact_fraction: np.ndarray
    num_frames: np.ndarray
    skate_touching: np.ndarray

    def mean(self) -> dict[str, float]:
        """Means over motions (each motion weighs the same), keyed as in the paper's tables."""
        return {
            "Penetrate": float(np.mean(self.penetrate)),
            "Float": float(np.mean(self.floating)),
            "Skate": float(np.mean(self.skate)),
            "Phys-Err": float(np.mean(self.phys_err)),
            "Float (all frames)": float(np.mean(self.float_all)),
            "Flight frames": float(np.mean(self.flight_fraction)),
            "Contact pairs": float(np.mean(self.contact_fraction)),
            "Skate (feet touching)": float(np.mean(self.skate_touching)),
        }

    @staticmethod
    def concatenate(parts: list["PhysicsMetrics"]) -> "PhysicsMetrics":
        """One :class:`PhysicsMetrics` holding the motions of ``parts`` in order."""
        if not parts:
            raise ValueError("parts: expected at least one PhysicsMetrics, got none")
        return PhysicsMetrics(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in PhysicsMetrics.__dataclass_fields__})


def _geom_arrays(body: BodySpec):
    g = body.geoms
    return (
        np.array([x.body for x in g], dtype=np.int64),
        np.array([int(x.type) for x in g], dtype=np.int64),
        np.array([x.size for x in g], dtype=np.float64),
        np.array([x.pos for x in g], dtype=np.float64),
        np.array([x.quat for x in g], dtype=np.float64),
    )


def geom_lowest_points(joints, global_quat, body: BodySpec | None = None):
    """Height of the lowest point of every collision geom, analytic per shape.

    Args:
        joints: (..., 24, 3) world joint positions (= body origins) [m], Z up, SMPL order.
        global_quat: (..., 24, 4) world body orientations, w-x-y-z.
        body: the humanoid whose ``geoms`` are placed (default: :func:`default_body`).

    Returns:
        (..., G) heights [m]: sphere ``c_z - r``; capsule ``c_z - |a_z| h - r`` (``a`` its axis);
        box ``c_z - sum_k |R_zk| s_k`` (``R`` its world orientation, ``s`` half extents).
        numpy in, numpy out; torch tensors in give a differentiable torch result.
    """
    body = body or default_body()
    is_torch = rot._is_torch(joints)
    if is_torch:
        import torch

        xp = torch
        cast = lambda a: torch.as_tensor(a, dtype=joints.dtype, device=joints.device)  # noqa: E731
    else:
        xp = np
        joints = np.asarray(joints, dtype=np.float64)
        global_quat = np.asarray(global_quat, dtype=np.float64)
        cast = lambda a: a  # noqa: E731
    nb = body.num_bodies
    if tuple(joints.shape[-2:]) != (nb, 3):
        raise ValueError(f"joints: expected shape (..., {nb}, 3), got {tuple(joints.shape)}")
    if tuple(global_quat.shape) != tuple(joints.shape[:-1]) + (4,):
        raise ValueError(f"global_quat: expected shape {tuple(joints.shape[:-1]) + (4,)} to match joints, "
                         f"got {tuple(global_quat.shape)}")
    gb, gt, gs, gp, gq = _geom_arrays(body)
    gs, gp, gq = cast(gs), cast(gp), cast(gq)
    qb = global_quat[..., gb, :]  # (..., G, 4)
    gp_b = gp + 0 * qb[..., :3]
    gq_b = gq + 0 * qb
    centre_z = joints[..., gb, 2] + rot.quat_rotate(qb, gp_b)[..., 2]
    R = rot.quat_to_matrix(rot.quat_mul(qb, gq_b))  # (..., G, 3, 3)
    rz = xp.abs(R[..., 2, :])  # (..., G, 3): |z component of each geom axis|
    sphere = gs[:, 0] + 0 * rz[..., 0]
    capsule = rz[..., 2] * gs[:, 1] + gs[:, 0]
    box = (rz * gs).sum(-1)
    is_sphere, is_capsule = cast(gt == GeomType.SPHERE), cast(gt == GeomType.CAPSULE)
    if is_torch:
        is_sphere, is_capsule = is_sphere.bool(), is_capsule.bool()
    extent = xp.where(is_sphere, sphere, xp.where(is_capsule, capsule, box))
    return centre_z - extent


def body_lowest_points(joints, global_quat, body: BodySpec | None = None):
    """Lowest geometry point of every body (..., 24) [m] (``inf`` for a body without geoms);
    numpy or torch like :func:`geom_lowest_points`."""
    body = body or default_body()
    low = geom_lowest_points(joints, global_quat, body)
    gb = np.array([g.body for g in body.geoms])
    cols = []
    for b in range(body.num_bodies):
        sel = np.flatnonzero(gb == b)
        if len(sel) == 0:
            cols.append(low[..., 0] * 0 + np.inf)
        elif rot._is_torch(low):
            cols.append(low[..., sel].amin(-1))
        else:
            cols.append(low[..., sel].min(-1))
    if rot._is_torch(low):
        import torch

        return torch.stack(cols, -1)
    return np.stack(cols, -1)


def foot_contacts(joints, global_quat, body: BodySpec | None = None, contact_height: float = 0.02) -> np.ndarray:
    """Ground contact of the four foot bodies (..., 4) bool, order :data:`FOOT_BODIES`.

    A body is in contact when its lowest geometry point is at most ``contact_height`` [m] high.
    """
    return body_lowest_points(joints, global_quat, body)[..., list(FOOT_BODIES)] <= contact_height


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [start, stop) of True in a 1-D bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def flight_frames(lowest, root_height, fps: float, config: PhysicsMetricsConfig = PhysicsMetricsConfig()) -> np.ndarray:
    """Frames inside flight phases, (T,) bool, of one motion.

    A flight phase is a maximal run of airborne frames (``lowest > contact_height``) with a
    supported frame before and after it (runs touching the clip's ends are not flights: their
    take-off or landing is not seen), lasting at most ``max_flight_s`` (``run / fps``), over
    which the pelvis falls: a quadratic fitted by least squares to the pelvis height over the
    airborne frames (over the run and its two supported neighbours when it has only 1 or 2
    frames) has a vertical acceleration of at most ``-min_fall_accel``.

    Args:
        lowest: (T,) lowest geometry point per frame [m].
        root_height: (T,) pelvis height per frame [m].
        fps: frame rate [Hz].
        config: the rules.
    """
    lowest = np.asarray(lowest, dtype=np.float64)
    root_height = np.asarray(root_height, dtype=np.float64)
    T = lowest.shape[0]
    out = np.zeros(T, dtype=bool)
    for a, b in _runs(lowest > config.contact_height):
        if a == 0 or b == T or (b - a) / fps > config.max_flight_s:
            continue
        # the airborne frames, or with 1-2 of them the run and its supported neighbours
        s = np.arange(a, b) if b - a >= 3 else np.arange(a - 1, b + 1)
        t = (s - a) / fps
        A = np.stack([np.ones_like(t), t, t * t], -1)
        coef, *_ = np.linalg.lstsq(A, root_height[s], rcond=None)
        if 2.0 * coef[2] <= -config.min_fall_accel:
            out[a:b] = True
    return out


def physics_metrics_arrays(joints, global_quat, fps: float, body: BodySpec | None = None,
                           config: PhysicsMetricsConfig = PhysicsMetricsConfig()) -> PhysicsMetrics:
    """Physics metrics of a batch of equal-length motions sampled at ``config.fps``.

    Args:
        joints: (N, T, 24, 3) or (T, 24, 3) world joint positions [m], Z up, SMPL order
            (numpy, or torch tensors, which are copied to numpy).
        global_quat: matching (..., 24, 4) world body orientations, w-x-y-z.
        fps: their frame rate [Hz]; must equal ``config.fps`` (resample with
            :func:`physics_metrics` on :class:`Motion` objects otherwise).
        body: the humanoid (default :func:`default_body`).
        config: the rules.

    Returns:
        :class:`PhysicsMetrics` with one entry per motion.
    """
    config.validate()
    if rot._is_torch(joints):
        joints = joints.detach().cpu().double().numpy()
    if rot._is_torch(global_quat):
        global_quat = global_quat.detach().cpu().double().numpy()
    if abs(fps - config.fps) > 1e-9:
        raise ValueError(f"fps: expected motions at config.fps = {config.fps}, got {fps}; "
                         "pass Motion objects to physics_metrics to resample them")
    joints = np.asarray(joints, dtype=np.float64)
    global_quat = np.asarray(global_quat, dtype=np.float64)
    if joints.ndim == 3:
        joints, global_quat = joints[None], global_quat[None]
    if joints.ndim != 4 or joints.shape[2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"joints: expected shape (N, T, 24, 3), got {joints.shape}")
    if global_quat.shape != joints.shape[:3] + (4,):
        raise ValueError(f"global_quat: expected shape {joints.shape[:3] + (4,)} to match joints, got {global_quat.shape}")
    N, T = joints.shape[:2]
    if T < 2:
        raise ValueError(f"joints: expected at least 2 frames, got {T}")
    for i in range(N):
        check_finite(f"joints[{i}]", joints[i])
        check_finite(f"global_quat[{i}]", global_quat[i])
    body = body or default_body()
    cfg = config
    body_low = body_lowest_points(joints, global_quat, body)  # (N, T, 24)
    lowest = body_low.min(-1)  # (N, T)
    pen = np.maximum(0.0, -lowest - cfg.tolerance)
    flo = np.maximum(0.0, lowest - cfg.tolerance)
    flight = np.zeros_like(lowest, dtype=bool)
    if cfg.exclude_flight:
        root_h = joints[:, :, 0, 2]
        for i in range(N):
            flight[i] = flight_frames(lowest[i], root_h[i], cfg.fps, cfg)
    flo_sup = np.where(flight, 0.0, flo)
    contact = body_low[..., list(FOOT_BODIES)] <= cfg.contact_height  # (N, T, 4)
    both = contact[:, 1:] & contact[:, :-1]  # (N, T-1, 4)
    feet = joints[..., list(FOOT_BODIES), :2]
    disp = np.linalg.norm(feet[:, 1:] - feet[:, :-1], axis=-1)  # (N, T-1, 4)
    n_c = both.sum(-1)
    skate_t = np.where(n_c > 0, (disp * both).sum(-1) / np.maximum(n_c, 1), 0.0)
    touching = both & (np.maximum(body_low[:, 1:], body_low[:, :-1])[..., list(FOOT_BODIES)] <= cfg.tolerance)
    touch_t = np.where(n_c > 0, (disp * touching).sum(-1) / np.maximum(n_c, 1), 0.0)
    mm = 1000.0
    p, f, s = pen.mean(1) * mm, flo_sup.mean(1) * mm, skate_t.mean(1) * mm
    return PhysicsMetrics(
        penetrate=p,
        floating=f,
        skate=s,
        phys_err=p + f + s,
        float_all=flo.mean(1) * mm,
        flight_fraction=flight.mean(1),
        contact_fraction=(n_c > 0).mean(1),
        num_frames=np.full(N, T),
        skate_touching=touch_t.mean(1) * mm,
    )


def physics_metrics(motions: Motion | list[Motion], body: BodySpec | None = None,
                    config: PhysicsMetricsConfig = PhysicsMetricsConfig()) -> PhysicsMetrics:
    """Physics metrics of :class:`Motion` objects of any lengths and rates (resampled to
    ``config.fps``); motions of equal resampled length are evaluated as one batch."""
    from ..motion.ops import resample

    if isinstance(motions, Motion):
        motions = [motions]
    if not motions:
        raise ValueError("motions: expected at least one Motion, got none")
    res = [resample(m, config.fps) for m in motions]
    for i, m in enumerate(res):
        if m.num_frames < 2:
            raise ValueError(f"motions[{i}]: expected at least 2 frames at {config.fps} fps, got {m.num_frames}")
    by_len: dict[int, list[int]] = {}
    for i, m in enumerate(res):
        by_len.setdefault(m.num_frames, []).append(i)
    parts: dict[int, PhysicsMetrics] = {}
    for T, idx in by_len.items():
        pm = physics_metrics_arrays(np.stack([res[i].joints for i in idx]), np.stack([res[i].global_quat for i in idx]),
                                    config.fps, body, config)
        for k, i in enumerate(idx):
            parts[i] = PhysicsMetrics(**{f: getattr(pm, f)[k:k + 1] for f in PhysicsMetrics.__dataclass_fields__})
    return PhysicsMetrics.concatenate([parts[i] for i in range(len(res))])
