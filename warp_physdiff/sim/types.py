"""The simulator's data types: :class:`SimConfig`, :class:`Model`, :class:`State`, :class:`Control`.

Layout (MuJoCo's for the model that :func:`warp_physdiff.body.mjcf.to_mjcf` exports), ``N`` envs,
``B`` bodies in depth-first order (the humanoid: ``B = 24``, SMPL -> depth-first permutation
:data:`warp_physdiff.body.skeleton.SMPL_TO_DFS`):

* ``q`` (N, 7 + 4 (B - 1)) = root position [m], root quaternion, one quaternion per other body
  (relative to its parent), all **w-x-y-z**; (N, 99) for the humanoid.
* ``qd`` (N, 6 + 3 (B - 1)) = root linear velocity, **world** frame [m/s]; root angular velocity,
  **root body** frame [rad/s]; each ball joint's angular velocity relative to its parent in the
  **child** frame [rad/s]; (N, 75) for the humanoid.

Z up, SI units. A body's frame has its origin at its joint (the root: the pelvis joint) and is
parallel to the world frame in the rest pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import warp as wp

from ..body.geometry import GeomType
from ..body.spec import BodySpec, geom_extent_z
from ..kernels.contact import MAX_POINTS_PER_BODY
from ..motion import rotations as rot

__all__ = ["SimConfig", "Model", "State", "Control", "TorchState", "TorchControl", "contact_points", "depth_first_order"]


@dataclass(frozen=True)
class SimConfig:
    """Simulation options (rates, gravity, contact model).

    Attributes:
        substeps: integration steps per 1/60 s: ``dt = 1 / (60 substeps)``; one 30 Hz control
            step is ``2 substeps`` integration steps.
        gravity: gravity vector, world frame [m/s^2].
        contact: ground contact on (every geom against the plane ``z = ground_height``).
        contact_stiffness: normal spring per contact point [N/m].
        contact_damping: normal damper per contact point [N s/m].
        friction_vel_eps: tangential speed below which Coulomb friction becomes viscous [m/s].
        ground_height: height of the ground plane [m].
        cuda_graph: on CUDA, capture the substep loop of :meth:`Simulator.step` as a CUDA graph.
        kernel_layout: "auto" (default: "fused" on CPU, "levels" on CUDA), "fused" (kinematics,
            ABA and integration one thread per env, one launch each; fastest on CPU) or "levels"
            (one launch per tree depth level with a thread per env and body, the differentiable
            path's kernels; 1.8x the fused layout's throughput at 8192 envs on one H100, see
            docs/sim.md). Same dynamics up to float32 rounding. ``Simulator(requires_grad=True)``
            always uses "levels". On CUDA "levels" adds sibling bodies' articulated inertias
            into their parent with atomic adds, whose order varies from run to run, so two runs
            agree only to float32 rounding (about 1e-6 m after a few steps with contact); "fused"
            is bitwise reproducible.
        joint_limits: enforce ``BodySpec.joint_range`` on every ball joint (per axis of the
            rotation vector ``log(q)``; one-sided implicit spring-damper, see docs/sim.md).
            Configs restored by :meth:`from_dict` without this key get False (they ran without).
        limit_stiffness: spring of a joint limit per axis beyond its range [N m/rad].
        limit_damping: damper of a joint limit per axis beyond its range [N m s/rad].
    """

    substeps: int = 2
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    contact: bool = True
    contact_stiffness: float = 1.0e6
    contact_damping: float = 1.0e3
    friction_vel_eps: float = 0.01
    ground_height: float = 0.0
    cuda_graph: bool = True
    kernel_layout: str = "auto"
    joint_limits: bool = True
    limit_stiffness: float = 2.0e4
    limit_damping: float = 100.0

    @staticmethod
    def from_dict(d: dict) -> "SimConfig":
        """Rebuild a config from ``dataclasses.asdict`` output (unknown keys raise ``ValueError``).

        A dict without ``joint_limits`` was saved before joint limits existed (the shipped
        imitation policy and its checkpoints were trained without them), so it gives
        ``joint_limits=False``; the other missing keys take their defaults."""
        if not isinstance(d, dict):
            raise ValueError(f"SimConfig.from_dict: expected a dict, got {type(d).__name__}")
        names = {f.name for f in fields(SimConfig)}
        extra = set(d) - names
        if extra:
            raise ValueError(f"config: unknown SimConfig fields {sorted(extra)}")
        kw = dict(d)
        kw["gravity"] = tuple(kw.get("gravity", SimConfig.gravity))
        kw.setdefault("joint_limits", False)
        return SimConfig(**kw)

    def __post_init__(self) -> None:
        if not (isinstance(self.substeps, (int, np.integer)) and self.substeps >= 1):
            raise ValueError(f"SimConfig.substeps: expected an integer >= 1, got {self.substeps!r}")
        if len(self.gravity) != 3 or not np.all(np.isfinite(self.gravity)):
            raise ValueError(f"SimConfig.gravity: expected 3 finite numbers, got {self.gravity!r}")
        if not isinstance(self.joint_limits, (bool, np.bool_)):
            raise ValueError(f"SimConfig.joint_limits: expected True or False, got {self.joint_limits!r}")
        for name in ("contact_stiffness", "contact_damping", "friction_vel_eps", "limit_stiffness", "limit_damping"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"SimConfig.{name}: expected a non-negative number, got {v!r}")
        if self.kernel_layout not in ("auto", "fused", "levels"):
            raise ValueError(f"SimConfig.kernel_layout: expected 'auto', 'fused' or 'levels', got {self.kernel_layout!r}")
        if self.friction_vel_eps <= 0:
            raise ValueError(f"SimConfig.friction_vel_eps: expected a positive speed, got {self.friction_vel_eps!r}")

    @property
    def control_dt(self) -> float:
        """Control period [s] (30 Hz)."""
        return 1.0 / 30.0

    @property
    def dt(self) -> float:
        """Integration step [s]: ``1 / (60 substeps)``."""
        return 1.0 / (60.0 * self.substeps)

    @property
    def steps_per_control(self) -> int:
        """Integration steps per control step: ``2 substeps``."""
        return 2 * self.substeps


def depth_first_order(parents) -> np.ndarray:
    """Depth-first order of a tree given by ``parents`` (-1 for the one root): children visited
    in index order, as MuJoCo numbers nested bodies. Returns the original index of each body."""
    parents = [int(p) for p in parents]
    roots = [i for i, p in enumerate(parents) if p < 0]
    if len(roots) != 1:
        raise ValueError(f"parents: expected exactly one root (-1), got {len(roots)}")
    children: dict[int, list[int]] = {i: [] for i in range(len(parents))}
    for i, p in enumerate(parents):
        if p >= 0:
            if not 0 <= p < len(parents):
                raise ValueError(f"parents[{i}]: expected an index in [0, {len(parents)}), got {p}")
            children[p].append(i)
    order: list[int] = []
    stack = [roots[0]]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children[i]))
    if len(order) != len(parents):
        raise ValueError("parents: not a tree (a cycle or an unreachable body)")
    return np.array(order, dtype=np.int64)


def _spatial_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """6x6 spatial inertia about the body origin (angular; linear), body frame."""
    cx = np.array([[0, -com[2], com[1]], [com[2], 0, -com[0]], [-com[1], com[0], 0]])
    out = np.zeros((6, 6))
    out[:3, :3] = inertia_com - mass * cx @ cx
    out[:3, 3:] = mass * cx
    out[3:, :3] = -mass * cx
    out[3:, 3:] = mass * np.eye(3)
    return out


def _lowest_rest_point(spec: BodySpec, order: np.ndarray) -> float:
    """Height [m] of the lowest geometry point relative to the root in the rest pose (any tree)."""
    pos = np.zeros((len(order), 3))
    for i in order:  # parents first
        p = int(spec.parents[i])
        if p >= 0:
            pos[i] = pos[p] + np.asarray(spec.offsets[i], dtype=np.float64)
    low = min((pos[g.body] + g.pos)[2] - geom_extent_z(g) for g in spec.geoms) if spec.geoms else 0.0
    return float(low)


def contact_points(geom) -> list[tuple[np.ndarray, float]]:
    """The ground-contact candidates of one geom, as the simulator uses them: a list of (point in
    the body frame (3,) [m], radius [m]); a sphere's centre, a capsule's two end centres, a box's
    eight corners (radius 0)."""
    R = rot.quat_to_matrix(np.asarray(geom.quat, dtype=np.float64))
    c = np.asarray(geom.pos, dtype=np.float64)
    if geom.type == GeomType.SPHERE:
        return [(c, float(geom.size[0]))]
    if geom.type == GeomType.CAPSULE:
        axis = R[:, 2] * float(geom.size[1])
        return [(c + axis, float(geom.size[0])), (c - axis, float(geom.size[0]))]
    h = np.asarray(geom.size, dtype=np.float64)
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                pts.append((c + R @ (h * np.array([sx, sy, sz])), 0.0))
    return pts


@dataclass
class Model:
    """Static description of ``num_envs`` identical articulated bodies on one device.

    Build with :meth:`from_spec`. Arrays are Warp arrays in depth-first body order.

    Attributes:
        spec: the body in its original order (SMPL order for the humanoid).
        body_order: original (spec) index of each simulated body, (B,);
            ``x_sim = x_spec[body_order]``.
        num_envs: N.
        num_bodies: B.
        nq: 7 + 4 (B - 1).
        nv: 6 + 3 (B - 1).
        device: Warp device name ("cpu", "cuda:0").
        config: the :class:`SimConfig`.
        rest_height: root height [m] that puts the rest pose's lowest point on the ground.
        body_parent: parent of each body (-1 for the root), (B,) int.
        joint_offset: joint position in the parent frame [m], (B,) vec3.
        body_mass: [kg], (B,).
        body_com: centre of mass in the body frame [m], (B,) vec3.
        body_inertia: spatial inertia about the body origin in the body frame, (B,) 6x6.
        joint_armature: per-axis armature [kg m^2], (B,); 0 for the root.
        joint_damping: passive damping [N m s/rad], (B,); 0 for the root.
        joint_kp: PD stiffness [N m/rad], (B,).
        joint_kd: PD damping [N m s/rad], (B,).
        joint_torque_limit: per-axis limit of the explicit PD torque [N m], (B,).
        joint_limit_lo: lower per-axis joint range about the body's X, Y, Z axes [rad], (B,) vec3.
        joint_limit_hi: upper per-axis joint range [rad], (B,) vec3 (``spec.joint_range`` in
            depth-first order; the root's entry is unused).
        body_point_start: first contact point of each body, (B,) int.
        body_point_count: number of contact points of each body, (B,) int.
        point_pos: contact point in its body's frame [m], (P,) vec3.
        point_radius: radius around the point [m], (P,).
        point_mu: Coulomb friction coefficient, (P,).
        gravity: ``config.gravity`` as a Warp vec3 [m/s^2].
    """

    spec: BodySpec
    body_order: np.ndarray
    num_envs: int
    num_bodies: int
    nq: int
    nv: int
    device: str
    config: SimConfig
    rest_height: float
    body_parent: wp.array
    joint_offset: wp.array
    body_mass: wp.array
    body_com: wp.array
    body_inertia: wp.array
    joint_armature: wp.array
    joint_damping: wp.array
    joint_kp: wp.array
    joint_kd: wp.array
    joint_torque_limit: wp.array
    joint_limit_lo: wp.array
    joint_limit_hi: wp.array
    body_point_start: wp.array
    body_point_count: wp.array
    point_pos: wp.array
    point_radius: wp.array
    point_mu: wp.array
    gravity: wp.vec3 = field(default_factory=wp.vec3)

    @classmethod
    def from_spec(cls, spec: BodySpec, num_envs: int = 1, device: str = "cpu", config: SimConfig | None = None) -> "Model":
        """Build the model of ``spec`` (any tree: the humanoid or a single body) for ``num_envs``
        envs on Warp ``device``.

        Example::

            from warp_physdiff.body import default_body
            from warp_physdiff.sim import Model, SimConfig, Simulator
            model = Model.from_spec(default_body(), num_envs=64, device="cpu", config=SimConfig())
            sim = Simulator(model)
        """
        config = config or SimConfig()
        if not isinstance(config, SimConfig):
            raise ValueError(f"config: expected a SimConfig, got {type(config).__name__}")
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        from ..devices import warp_device

        dev = warp_device(device)
        order = depth_first_order(spec.parents)
        inv = np.argsort(order)
        nb = len(order)
        parent = np.array([-1 if spec.parents[i] < 0 else int(inv[spec.parents[i]]) for i in order], dtype=np.int32)
        offsets = np.asarray(spec.offsets, dtype=np.float64)[order].copy()
        offsets[0] = 0.0
        mass = np.asarray(spec.mass, dtype=np.float64)[order]
        com = np.asarray(spec.com, dtype=np.float64)[order]
        inertia_com = np.asarray(spec.inertia, dtype=np.float64)[order]
        if np.any(mass <= 0) or not np.all(np.isfinite(mass)):
            raise ValueError("spec.mass: expected positive finite masses")
        inertia6 = np.stack([_spatial_inertia(mass[b], com[b], inertia_com[b]) for b in range(nb)])
        pts, radius, mu, start, count = [], [], [], [], []
        for b in range(nb):
            start.append(len(pts))
            for g in spec.geoms:
                if g.body == order[b]:
                    for p, r in contact_points(g):
                        pts.append(p)
                        radius.append(r)
                        mu.append(float(g.friction))
            count.append(len(pts) - start[-1])
            if count[-1] > MAX_POINTS_PER_BODY:
                raise ValueError(f"spec.geoms: body {spec.names[order[b]]!r} has {count[-1]} contact points; "
                                 f"expected at most {MAX_POINTS_PER_BODY} (a box has 8, a capsule 2, a sphere 1)")
        if not pts:
            pts, radius, mu = [np.zeros(3)], [0.0], [0.0]
        jr = np.asarray(spec.joint_range, dtype=np.float64)
        if jr.shape != (nb, 3, 2) or not np.all(np.isfinite(jr)) or np.any(jr[..., 0] > jr[..., 1]):
            raise ValueError(f"spec.joint_range: expected finite ({nb}, 3, 2) ranges [rad] with lo <= hi, "
                             f"got shape {jr.shape}")
        jr = jr[order]

        def arr(x, dtype):
            return wp.array(np.asarray(x), dtype=dtype, device=dev)

        f32 = np.float32
        return cls(
            spec=spec,
            body_order=order,
            num_envs=int(num_envs),
            num_bodies=nb,
            nq=7 + 4 * (nb - 1),
            nv=6 + 3 * (nb - 1),
            device=str(dev),
            config=config,
            rest_height=float(config.ground_height - _lowest_rest_point(spec, order)),
            body_parent=arr(parent, wp.int32),
            joint_offset=arr(offsets.astype(f32), wp.vec3),
            body_mass=arr(mass.astype(f32), wp.float32),
            body_com=arr(com.astype(f32), wp.vec3),
            body_inertia=arr(inertia6.astype(f32), wp.spatial_matrix),
            joint_armature=arr(np.asarray(spec.armature, dtype=f32)[order], wp.float32),
            joint_damping=arr(np.asarray(spec.damping, dtype=f32)[order], wp.float32),
            joint_kp=arr(np.asarray(spec.kp, dtype=f32)[order], wp.float32),
            joint_kd=arr(np.asarray(spec.kd, dtype=f32)[order], wp.float32),
            joint_torque_limit=arr(np.asarray(spec.torque_limit, dtype=f32)[order], wp.float32),
            joint_limit_lo=arr(jr[:, :, 0].astype(f32), wp.vec3),
            joint_limit_hi=arr(jr[:, :, 1].astype(f32), wp.vec3),
            body_point_start=arr(np.array(start, dtype=np.int32), wp.int32),
            body_point_count=arr(np.array(count, dtype=np.int32), wp.int32),
            point_pos=arr(np.array(pts, dtype=f32), wp.vec3),
            point_radius=arr(np.array(radius, dtype=f32), wp.float32),
            point_mu=arr(np.array(mu, dtype=f32), wp.float32),
            gravity=wp.vec3(*[float(g) for g in config.gravity]),
        )

    def rest_q(self) -> np.ndarray:
        """Rest pose (identity rotations, root at :attr:`rest_height`) as ``q`` (nq,) float64."""
        q = np.zeros(self.nq)
        q[2] = self.rest_height
        q[3] = 1.0
        q[7::4] = 1.0
        return q


@dataclass
class TorchState:
    """Zero-copy torch views of a :class:`State` (same memory; shapes as there)."""

    q: "object"
    qd: "object"
    body_pos: "object"
    body_quat: "object"
    body_lin_vel: "object"
    body_ang_vel: "object"
    nonfinite: "object"


@dataclass
class State:
    """Mutable simulation state of N envs (Warp arrays on the model's device).

    Attributes:
        q: generalized positions, (N, nq) float32 (see the module docstring).
        qd: generalized velocities, (N, nv) float32.
        body_pos: world position of each body origin (its joint) [m], (N, B) vec3 (torch (N, B, 3)).
        body_quat: world orientation of each body, w-x-y-z, (N, B, 4) float32.
        body_lin_vel: world linear velocity of each body origin [m/s], (N, B) vec3.
        body_ang_vel: world angular velocity of each body [rad/s], (N, B) vec3.
        nonfinite: 1 where the env's state became NaN/inf (sticky until reset), (N,) int32.
        body_rot: world orientation as Warp quaternions (x-y-z-w), (N, B); internal.
        body_vel: spatial velocity in body coordinates (angular; origin linear), (N, B); internal.
    """

    q: wp.array
    qd: wp.array
    body_pos: wp.array
    body_quat: wp.array
    body_lin_vel: wp.array
    body_ang_vel: wp.array
    nonfinite: wp.array
    body_rot: wp.array
    body_vel: wp.array
    _torch: TorchState | None = None

    @classmethod
    def zeros(cls, num_envs: int, num_bodies: int, device, requires_grad: bool = False) -> "State":
        """All-zero arrays (not a valid pose: use :meth:`Simulator.make_state`); with
        ``requires_grad`` the float arrays have gradients (the differentiable path)."""
        n, b, g = num_envs, num_bodies, requires_grad
        return cls(
            q=wp.zeros((n, 7 + 4 * (b - 1)), dtype=wp.float32, device=device, requires_grad=g),
            qd=wp.zeros((n, 6 + 3 * (b - 1)), dtype=wp.float32, device=device, requires_grad=g),
            body_pos=wp.zeros((n, b), dtype=wp.vec3, device=device, requires_grad=g),
            body_quat=wp.zeros((n, b, 4), dtype=wp.float32, device=device, requires_grad=g),
            body_lin_vel=wp.zeros((n, b), dtype=wp.vec3, device=device, requires_grad=g),
            body_ang_vel=wp.zeros((n, b), dtype=wp.vec3, device=device, requires_grad=g),
            nonfinite=wp.zeros(n, dtype=wp.int32, device=device),
            body_rot=wp.zeros((n, b), dtype=wp.quat, device=device, requires_grad=g),
            body_vel=wp.zeros((n, b), dtype=wp.spatial_vector, device=device, requires_grad=g),
        )

    @property
    def num_envs(self) -> int:
        return self.q.shape[0]

    def torch(self) -> TorchState:
        """Zero-copy torch views (``wp.to_torch``) of the public arrays; writes go to the state."""
        if self._torch is None:
            self._torch = TorchState(
                q=wp.to_torch(self.q),
                qd=wp.to_torch(self.qd),
                body_pos=wp.to_torch(self.body_pos),
                body_quat=wp.to_torch(self.body_quat),
                body_lin_vel=wp.to_torch(self.body_lin_vel),
                body_ang_vel=wp.to_torch(self.body_ang_vel),
                nonfinite=wp.to_torch(self.nonfinite),
            )
        return self._torch

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies of the public arrays (a sync; not for the hot loop). Copies even on CPU,
        where ``wp.array.numpy()`` would return a view that the next step overwrites."""
        return {
            "q": self.q.numpy().copy(),
            "qd": self.qd.numpy().copy(),
            "body_pos": self.body_pos.numpy().copy(),
            "body_quat": self.body_quat.numpy().copy(),
            "body_lin_vel": self.body_lin_vel.numpy().copy(),
            "body_ang_vel": self.body_ang_vel.numpy().copy(),
            "nonfinite": self.nonfinite.numpy().copy(),
        }


@dataclass
class TorchControl:
    """Zero-copy torch views of a :class:`Control`."""

    joint_target: "object"
    root_wrench: "object"


@dataclass
class Control:
    """Control inputs, held over one :meth:`Simulator.step` (one 30 Hz control step).

    Attributes:
        joint_target: PD target of each ball joint (bodies 1..B-1, depth-first order),
            w-x-y-z relative to the parent, (N, B - 1, 4) float32; identity by default.
        root_wrench: wrench on the root body: force [N] then torque [N m], world frame, applied at
            the root body's centre of mass, (N, 6) float32; zero by default.
    """

    joint_target: wp.array
    root_wrench: wp.array
    _torch: TorchControl | None = None

    @classmethod
    def identity(cls, num_envs: int, num_bodies: int, device, requires_grad: bool = False) -> "Control":
        """Identity targets, zero wrench; with ``requires_grad`` both arrays have gradients."""
        tgt = np.zeros((num_envs, max(num_bodies - 1, 1), 4), dtype=np.float32)
        tgt[..., 0] = 1.0
        return cls(
            joint_target=wp.array(tgt, dtype=wp.float32, device=device, requires_grad=requires_grad),
            root_wrench=wp.zeros((num_envs, 6), dtype=wp.float32, device=device, requires_grad=requires_grad),
        )

    def torch(self) -> TorchControl:
        """Zero-copy torch views; write targets and wrenches through them."""
        if self._torch is None:
            self._torch = TorchControl(joint_target=wp.to_torch(self.joint_target), root_wrench=wp.to_torch(self.root_wrench))
        return self._torch
