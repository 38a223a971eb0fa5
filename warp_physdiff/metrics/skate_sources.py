"""Kinds of foot skate: the touching part of the Skate metric split into sliding, rolling, chatter and hover.

:attr:`PhysicsMetrics.skate_touching` counts the horizontal displacement of the foot joints
(L_Ankle, L_Foot, R_Ankle, R_Foot) over frame pairs where the foot body's lowest geometry point
is at most 5 mm high in both frames. A joint can move while its body touches the ground in four
ways, which this module tells apart per foot body and frame pair ``t -> t+1``:

* **sliding**: the body is in contact in both frames and every contact point in contact at
  ``t`` or ``t+1`` moves horizontally by more than ``fixed_speed / fps``: the sole slips on
  the ground;
* **rolling**: the body is in contact in both frames and at least one of those contact points
  stays put (moves at most ``fixed_speed / fps``) while the joint moves: the foot pivots over a
  toe or heel edge;
* **chatter**: the body touches by the 5 mm rule in both frames and is in contact in exactly
  one of them: it lifts off, comes down, or bounces at the contact;
* **hover**: the body touches by the 5 mm rule in both frames but is in contact in neither:
  it skims the ground within 5 mm.

Bounces are counted too: runs of frames out of contact lasting at most ``max_bounce_s`` between
two frames in contact.

Contact points are those of the simulator (``kernels/contact.py``): for every geom of the body,
a sphere's centre, a capsule's two end-sphere centres, a box's 8 corners; the point's lowest
point is its position minus its radius along Z. A point is in contact when that lowest point is
below ``point_contact_height`` (0: it penetrates the ground, when the simulator's normal spring
acts on it; the damper may make the force briefly pull, so penetration > 0 is the contact rule,
not the force sign). A body is in contact when any of its points is.

The split is exact: ``sliding + rolling + chatter + hover = touching``, and ``touching`` summed over the
four foot bodies is :attr:`PhysicsMetrics.skate_touching` at the same frame rate (each frame
pair's sum over feet divided by the number of feet in contact by the 2 cm rule, as the metric
does). Velocities are finite differences over one frame (1 / fps), not the simulator's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.spec import BodySpec, default_body
from ..motion import rotations as rot
from ..motion.motion import Motion, check_finite
from ..sim.types import contact_points
from .physics import FOOT_BODIES, _runs, body_lowest_points

__all__ = ["SkateSourcesConfig", "SkateSources", "foot_contact_points", "skate_sources_arrays", "skate_sources"]


@dataclass(frozen=True)
class SkateSourcesConfig:
    """Rules of the skate split (module docstring).

    Attributes:
        touch_height: a foot body touches when its lowest geometry point is at most this high [m]
            (the metric's tolerance, 5 mm).
        contact_height: the metric's contact rule for the per-pair foot count [m] (2 cm).
        point_contact_height: a contact point is in contact when its lowest point is below this
            height [m]; 0 is the simulator's rule (penetration > 0); give ``touch_height`` for
            kinematic motions (geometric contact only).
        fixed_speed: a contact point moving horizontally at most this fast stays put [m/s].
        max_bounce_s: longest run out of contact between two contacts that counts as a bounce [s].
    """

    touch_height: float = 0.005
    contact_height: float = 0.02
    point_contact_height: float = 0.0
    fixed_speed: float = 0.05
    max_bounce_s: float = 0.1

    def validate(self) -> None:
        for name in ("touch_height", "contact_height", "fixed_speed", "max_bounce_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"SkateSourcesConfig.{name}: expected a finite number >= 0, got {v!r}")
        if not np.isfinite(self.point_contact_height):
            raise ValueError(f"SkateSourcesConfig.point_contact_height: expected a finite height [m], "
                             f"got {self.point_contact_height!r}")


@dataclass
class SkateSources:
    """Per motion and foot body (order :data:`FOOT_BODIES`): contact and the skate split.

    Attributes:
        contact_share: (N, 4) fraction of frames in contact (a contact point in contact).
        slip_sum: (N, 4) sum over (contact point, frame pair) in contact in both frames of the
            point's horizontal speed [m/s]; ``slip_sum / slip_count`` is the mean slip speed.
        slip_count: (N, 4) number of those (point, frame pair) terms.
        slip_fast: (N, 4) how many of them move faster than ``fixed_speed``.
        touching: (N, 4) the foot body's part of ``skate_touching`` [mm per frame pair].
        sliding: (N, 4) part of ``touching`` from sliding frame pairs [mm].
        rolling: (N, 4) part from rolling frame pairs [mm].
        chatter: (N, 4) part from chatter frame pairs (in contact in one of the two frames) [mm].
        hover: (N, 4) part from hover frame pairs (in contact in neither frame) [mm].
        bounces: (N, 4) bounces (short runs out of contact between two contacts) per motion.
        duration: (N,) length of each motion [s] (``T / fps``).
        fps: the frame rate the split was computed at [Hz].
    """

    contact_share: np.ndarray
    slip_sum: np.ndarray
    slip_count: np.ndarray
    slip_fast: np.ndarray
    touching: np.ndarray
    sliding: np.ndarray
    rolling: np.ndarray
    chatter: np.ndarray
    hover: np.ndarray
    bounces: np.ndarray
    duration: np.ndarray
    fps: float

    @staticmethod
    def concatenate(parts: list["SkateSources"]) -> "SkateSources":
        """The motions of ``parts`` (all at one fps) in order."""
        if not parts:
            raise ValueError("parts: expected at least one SkateSources, got none")
        if len({p.fps for p in parts}) != 1:
            raise ValueError(f"parts: expected one fps, got {sorted({p.fps for p in parts})}")
        keys = [k for k in SkateSources.__dataclass_fields__ if k != "fps"]
        return SkateSources(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in keys}, fps=parts[0].fps)

    def mean_slip_speed(self) -> np.ndarray:
        """(4,) slip speed of the contact points in contact, pooled over motions [m/s] (nan if none)."""
        c = self.slip_count.sum(0)
        return np.where(c > 0, self.slip_sum.sum(0) / np.maximum(c, 1), np.nan)

    def bounce_rate(self) -> np.ndarray:
        """(4,) bounces per second of motion, pooled over motions."""
        return self.bounces.sum(0) / self.duration.sum()

    def slipping_share(self) -> np.ndarray:
        """(4,) fraction of the (contact point, frame pair) terms in contact that move faster
        than ``fixed_speed``, pooled over motions (nan if none)."""
        c = self.slip_count.sum(0)
        return np.where(c > 0, self.slip_fast.sum(0) / np.maximum(c, 1), np.nan)


def foot_contact_points(body: BodySpec | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """The simulator's contact points of each foot body (order :data:`FOOT_BODIES`): per body
    ``(points (P, 3) in the body frame [m], radii (P,) [m])``."""
    body = body or default_body()
    out = []
    for b in FOOT_BODIES:
        pr = [pr for g in body.geoms if g.body == b for pr in contact_points(g)]
        if not pr:
            raise ValueError(f"body: foot body {body.names[b]!r} has no collision geometry")
        out.append((np.array([p for p, _ in pr], dtype=np.float64), np.array([r for _, r in pr], dtype=np.float64)))
    return out


def skate_sources_arrays(joints, global_quat, fps: float, body: BodySpec | None = None,
                         config: SkateSourcesConfig = SkateSourcesConfig()) -> SkateSources:
    """The skate split of a batch of equal-length motions.

    Args:
        joints: (N, T, 24, 3) or (T, 24, 3) world joint positions (= body origins) [m], Z up, SMPL order.
        global_quat: matching (..., 24, 4) world body orientations, w-x-y-z.
        fps: their frame rate [Hz].
        body: the humanoid (default :func:`default_body`).
        config: the rules.
    """
    config.validate()
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate [Hz], got {fps!r}")
    joints = np.asarray(joints, dtype=np.float64)
    global_quat = np.asarray(global_quat, dtype=np.float64)
    if joints.ndim == 3:
        joints, global_quat = joints[None], global_quat[None]
    body = body or default_body()
    nb = body.num_bodies
    if joints.ndim != 4 or joints.shape[2:] != (nb, 3):
        raise ValueError(f"joints: expected shape (N, T, {nb}, 3), got {joints.shape}")
    if global_quat.shape != joints.shape[:3] + (4,):
        raise ValueError(f"global_quat: expected shape {joints.shape[:3] + (4,)} to match joints, got {global_quat.shape}")
    if joints.shape[1] < 2:
        raise ValueError(f"joints: expected at least 2 frames, got {joints.shape[1]}")
    check_finite("joints", joints)
    check_finite("global_quat", global_quat)
    N, T = joints.shape[:2]
    feet = list(FOOT_BODIES)
    low = body_lowest_points(joints, global_quat, body)[..., feet]  # (N, T, 4)
    in2cm = low <= config.contact_height
    n_c = (in2cm[:, 1:] & in2cm[:, :-1]).sum(-1)  # (N, T-1): the metric's divisor
    touching = (np.maximum(low[:, 1:], low[:, :-1]) <= config.touch_height)  # (N, T-1, 4)
    disp = np.linalg.norm(joints[:, 1:, feet, :2] - joints[:, :-1, feet, :2], axis=-1)
    contrib = np.where(touching, disp, 0.0) / np.maximum(n_c, 1)[..., None]  # (N, T-1, 4) [m]
    fixed = config.fixed_speed / fps
    shape = (N, 4)
    share, slip_sum, slip_cnt, slip_fast = np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
    kinds = {k: np.zeros(shape) for k in ("sliding", "rolling", "chatter", "hover")}
    bounces = np.zeros(shape)
    max_run = config.max_bounce_s * fps
    for f, (pts, rad) in enumerate(foot_contact_points(body)):
        b = feet[f]
        q = np.broadcast_to(global_quat[:, :, b, None, :], (N, T, len(pts), 4))
        pw = joints[:, :, b, None, :] + rot.quat_rotate(q, np.broadcast_to(pts, (N, T, len(pts), 3)))  # (N, T, P, 3)
        pc = (pw[..., 2] - rad) < config.point_contact_height  # (N, T, P)
        bc = pc.any(-1)  # (N, T)
        share[:, f] = bc.mean(1)
        move = np.linalg.norm(pw[:, 1:, :, :2] - pw[:, :-1, :, :2], axis=-1)  # (N, T-1, P)
        both_pt = pc[:, 1:] & pc[:, :-1]
        slip_sum[:, f] = (move * both_pt).sum((1, 2)) * fps
        slip_cnt[:, f] = both_pt.sum((1, 2))
        slip_fast[:, f] = (both_pt & (move > fixed)).sum((1, 2))
        either_pt = pc[:, 1:] | pc[:, :-1]
        anchor = np.where(either_pt, move, np.inf).min(-1)  # (N, T-1): the stillest point in contact
        both_body = bc[:, 1:] & bc[:, :-1]
        c = contrib[..., f]
        one_body = bc[:, 1:] ^ bc[:, :-1]
        kinds["chatter"][:, f] = np.where(one_body, c, 0.0).mean(1)
        kinds["hover"][:, f] = np.where(~(bc[:, 1:] | bc[:, :-1]), c, 0.0).mean(1)
        for i in range(N):
            bounces[i, f] = sum(1 for a, e in _runs(~bc[i]) if a > 0 and e < T and e - a <= max_run + 1e-9)
        kinds["rolling"][:, f] = np.where(both_body & (anchor <= fixed), c, 0.0).mean(1)
        kinds["sliding"][:, f] = np.where(both_body & (anchor > fixed), c, 0.0).mean(1)
    mm = 1000.0
    return SkateSources(contact_share=share, slip_sum=slip_sum, slip_count=slip_cnt, slip_fast=slip_fast,
                        touching=contrib.mean(1) * mm,
                        sliding=kinds["sliding"] * mm, rolling=kinds["rolling"] * mm, chatter=kinds["chatter"] * mm,
                        hover=kinds["hover"] * mm, bounces=bounces, duration=np.full(N, T / fps), fps=float(fps))


def skate_sources(motions: Motion | list[Motion], fps: float | None = None, body: BodySpec | None = None,
                  config: SkateSourcesConfig = SkateSourcesConfig()) -> SkateSources:
    """The skate split of :class:`Motion` objects of any lengths, all resampled to ``fps``
    (None: they must share one rate, used as it is)."""
    from ..motion.ops import resample

    if isinstance(motions, Motion):
        motions = [motions]
    if not motions or not all(isinstance(m, Motion) for m in motions):
        raise ValueError("motions: expected a non-empty list of Motion")
    if fps is None:
        rates = {float(m.fps) for m in motions}
        if len(rates) != 1:
            raise ValueError(f"fps: the motions have several rates {sorted(rates)}; give the rate to resample to")
        fps = rates.pop()
    res = [m if abs(m.fps - fps) < 1e-9 else resample(m, fps) for m in motions]
    return SkateSources.concatenate([skate_sources_arrays(m.joints, m.global_quat, fps, body, config) for m in res])
