"""The batched articulated-body simulator: :class:`Simulator`.

One :meth:`Simulator.step` is one 30 Hz control step: ``2 * config.substeps`` integration steps
of ``dt = 1 / (60 substeps)``, each

1. forward kinematics of the step's input state (body poses and velocities),
2. gravity and the root wrench as body forces,
3. ground contact (explicit forces plus implicit "virtual mass"),
4. stable PD toward the joint targets (explicit torques plus implicit joint inertia),
5. articulated-body forward dynamics,
6. semi-implicit Euler integration into the next state buffer, with the per-env NaN flag.

Every substep writes a fresh state buffer (the simulator holds ``2 substeps - 1`` of them), so
no array read in a substep is overwritten by it. See ``docs/sim.md`` for the model and its
verification.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels import contact as _contact
from ..kernels import dynamics as _dynamics
from ..kernels import integrate as _integrate
from ..kernels import kinematics as _kinematics
from ..kernels import pd as _pd
from ..motion import rotations as rot
from .types import Control, Model, State

__all__ = ["Simulator"]

try:
    import torch
except ImportError:  # pragma: no cover
    torch = None


class _Scratch:
    """Per-substep work arrays of N envs (forces, implicit inertias, ABA intermediates).

    With ``requires_grad`` (the differentiable path, one scratch per integration step) every
    array has a gradient and the scratch also holds the step's body poses and velocities
    (``body_pos``, ``body_rot``, ``body_vel``), so that no state's fields are written twice on a
    tape."""

    def __init__(self, n: int, nb: int, nv: int, device, requires_grad: bool = False) -> None:
        z = lambda shape, dtype: wp.zeros(shape, dtype=dtype, device=device, requires_grad=requires_grad)  # noqa: E731
        self.body_f_ext = z((n, nb), wp.spatial_vector)
        self.body_inertia_ext = z((n, nb), wp.spatial_matrix)
        self.contact_depth = z((n, nb), wp.float32)
        self.tau = z((n, nv), wp.float32)
        self.joint_inertia = z((n, nb), wp.vec3)
        self.qdd = z((n, nv), wp.float32)
        self.art_inertia = z((n, nb), wp.spatial_matrix)
        self.art_bias = z((n, nb), wp.spatial_vector)
        self.vel_product = z((n, nb), wp.spatial_vector)
        self.d_inv = z((n, nb), wp.mat33)
        self.u = z((n, nb), wp.vec3)
        self.acc = z((n, nb), wp.spatial_vector)
        self.root_wrench = z((n, 6), wp.float32)
        if requires_grad:
            self.body_pos = z((n, nb), wp.vec3)
            self.body_rot = z((n, nb), wp.quat)
            self.body_vel = z((n, nb), wp.spatial_vector)


def _depth_levels(model: Model) -> list:
    """Body indices per tree depth 1, 2, ... (the root is depth 0), as int32 Warp arrays."""
    parent = model.body_parent.numpy()
    depth = np.zeros(model.num_bodies, dtype=np.int64)
    for b in range(1, model.num_bodies):  # depth-first order: parents first
        depth[b] = depth[parent[b]] + 1
    return [wp.array(np.flatnonzero(depth == d).astype(np.int32), dtype=wp.int32, device=model.device)
            for d in range(1, int(depth.max()) + 1)]


def _as_array(name: str, x, shape: tuple, device: str, allow_batch_shape: bool = False):
    """Validate ``x`` (numpy or torch, floating) of ``shape`` and return it as a float32 numpy
    array or a float32 torch tensor on ``device``; ``ValueError`` names ``name`` otherwise."""
    if torch is not None and isinstance(x, torch.Tensor):
        if not x.dtype.is_floating_point:
            raise ValueError(f"{name}: expected a floating-point tensor, got dtype {x.dtype}")
        if str(x.device) != device:
            raise ValueError(f"{name}: expected a tensor on device {device!r} (the model's), got {x.device}")
        if tuple(x.shape) != tuple(shape):
            raise ValueError(f"{name}: expected shape {tuple(shape)}, got {tuple(x.shape)}")
        return x.detach().to(torch.float32).contiguous()
    a = np.asarray(x)
    if a.dtype.kind != "f":
        raise ValueError(f"{name}: expected a floating-point array, got dtype {a.dtype}")
    if a.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)


class Simulator:
    """Batched simulator of a :class:`Model` (``num_envs`` copies of one articulated body).

    Example::

        from warp_physdiff.body import default_body
        from warp_physdiff.sim import Model, SimConfig, Simulator
        model = Model.from_spec(default_body(), num_envs=64, device="cpu", config=SimConfig())
        sim = Simulator(model)
        a, b = sim.make_state(), sim.make_state()  # q (64, 99), qd (64, 75), body poses
        control = sim.make_control()               # joint_target (64, 23, 4), root_wrench (64, 6)
        sim.reset(a, [0, 3], q=a.q.numpy()[:2])   # numpy or torch, (k, 99) / (k, 75)
        sim.step(a, b, control)                     # 1/30 s: 2 * substeps integration steps
        pos = b.torch().body_pos                    # (64, 24, 3) zero-copy torch view
        bad = b.torch().nonfinite                   # (64,) 1 where an env went NaN
    """

    def __init__(self, model: Model, requires_grad: bool = False) -> None:
        if not isinstance(model, Model):
            raise ValueError(f"model: expected a Model, got {type(model).__name__}")
        if not isinstance(requires_grad, bool):
            raise ValueError(f"requires_grad: expected a bool, got {requires_grad!r}")
        self.model = model
        self.requires_grad = requires_grad
        self.config = model.config
        self.device = model.device
        n, nb, nv = model.num_envs, model.num_bodies, model.nv
        self._scratch = _Scratch(n, nb, nv, self.device)
        self._substates = [State.zeros(n, nb, self.device) for _ in range(self.config.steps_per_control - 1)]
        self._graphs: dict[tuple[int, int, int], tuple] = {}  # CUDA graph per (state_in, state_out, control)
        self._fd_cache: dict[int, tuple[_Scratch, State]] = {}
        # the differentiable path: body indices per tree depth level (see step())
        self._levels = _depth_levels(model) if requires_grad or self.kernel_layout == "levels" else None

    @property
    def kernel_layout(self) -> str:
        """The layout this simulator runs: ``SimConfig.kernel_layout`` with "auto" resolved
        ("levels" on CUDA, "fused" on CPU)."""
        layout = self.config.kernel_layout
        if layout == "auto":
            layout = "levels" if wp.get_device(self.device).is_cuda else "fused"
        return layout

    # -- construction -------------------------------------------------------------------------
    def make_state(self) -> State:
        """A state in the rest pose (root at ``model.rest_height``, at rest), kinematics done;
        its arrays require grad when the simulator does."""
        s = State.zeros(self.model.num_envs, self.model.num_bodies, self.device, requires_grad=self.requires_grad)
        q = np.tile(self.model.rest_q().astype(np.float32), (self.model.num_envs, 1))
        s.q.assign(q)
        self._kinematics(s)
        return s

    def make_control(self) -> Control:
        """Identity joint targets and zero root wrench for every env (arrays that require grad
        when the simulator does)."""
        return Control.identity(self.model.num_envs, self.model.num_bodies, self.device, requires_grad=self.requires_grad)

    # -- state editing ------------------------------------------------------------------------
    def _env_ids(self, envs) -> np.ndarray:
        n = self.model.num_envs
        if torch is not None and isinstance(envs, torch.Tensor):
            envs = envs.detach().cpu().numpy()
        e = np.asarray(envs)
        if e.dtype == bool:
            if e.shape != (n,):
                raise ValueError(f"envs: expected a boolean mask of shape ({n},) or env indices, got shape {e.shape}")
            return np.flatnonzero(e)
        if e.dtype.kind not in "iu":
            raise ValueError(f"envs: expected env indices (ints) or a boolean mask ({n},), got dtype {e.dtype}")
        e = np.atleast_1d(e).astype(np.int64).ravel()
        if e.size and (e.min() < 0 or e.max() >= n):
            raise ValueError(f"envs: expected indices in [0, {n}), got {e.min()}..{e.max()}")
        return e

    def reset(self, state: State, envs, q, qd=None) -> None:
        """Set envs ``envs`` (indices (k,) or a boolean mask (N,)) of ``state`` to ``q`` (k, nq)
        and ``qd`` (k, nv) (default zero), clear their NaN flags and update body poses.

        Quaternions are normalized; non-finite or zero-norm input raises ``ValueError``.
        """
        self._check_state("state", state)
        ids = self._env_ids(envs)
        k = len(ids)
        m = self.model
        qn = np.array(_to_numpy(_as_array("q", q, (k, m.nq), self.device)), dtype=np.float64)
        qdn = np.zeros((k, m.nv)) if qd is None else np.array(_to_numpy(_as_array("qd", qd, (k, m.nv), self.device)), dtype=np.float64)
        if not (np.all(np.isfinite(qn)) and np.all(np.isfinite(qdn))):
            raise ValueError("q, qd: expected finite values")
        quats = np.concatenate([qn[:, 3:7, None].transpose(0, 2, 1), qn[:, 7:].reshape(k, -1, 4)], axis=1)
        norm = np.linalg.norm(quats, axis=-1, keepdims=True)
        if np.any(norm < 1e-6):
            raise ValueError("q: expected non-zero quaternions (w-x-y-z) at q[:, 3:7] and q[:, 7:]")
        quats = quats / norm
        qn[:, 3:7] = quats[:, 0]
        qn[:, 7:] = quats[:, 1:].reshape(k, -1)
        t = state.torch()
        idx = torch.as_tensor(ids, device=t.q.device)
        with torch.no_grad():  # also for arrays that require grad
            t.q[idx] = torch.as_tensor(qn, dtype=torch.float32, device=t.q.device)
            t.qd[idx] = torch.as_tensor(qdn, dtype=torch.float32, device=t.q.device)
            t.nonfinite[idx] = 0
        self._kinematics(state)

    # -- stepping -----------------------------------------------------------------------------
    def step(self, state_in: State, state_out: State, control: Control, *, graph: bool = True) -> None:
        """Advance every env by one 30 Hz control step (``2 substeps`` integration steps) from
        ``state_in`` to ``state_out`` under ``control`` (held over the step). ``state_in`` is
        not modified except for its body pose fields, which are recomputed from its ``q, qd``.

        ``graph``: with ``SimConfig.cuda_graph`` on a CUDA device, replay the step's own CUDA
        graph (captured on first use per (state_in, state_out, control)); ``False`` launches the
        same kernels one by one on Warp's current stream, as needed inside an enclosing capture
        (e.g. :class:`warp_physdiff.imitation.ImitationEnv`'s graphed step), where a nested
        capture or graph launch is not allowed.

        Differentiable path (``Simulator(model, requires_grad=True)``): the step may be recorded
        on a ``wp.Tape``; every integration step gets its own new state and work arrays
        (allocated per call), the kernels are the tape-safe variants (one launch per tree depth
        level), ``state_in`` is not modified at all, and no CUDA graph is used. On a tape, pass
        a new ``state_out`` to every step (a state written twice on a tape has wrong
        gradients); :func:`warp_physdiff.sim.rollout` does that for torch."""
        self._check_state("state_in", state_in)
        self._check_state("state_out", state_out)
        self._check_control(control)
        if state_in is state_out:
            raise ValueError("state_out: expected a different State than state_in (double buffering)")
        if not isinstance(graph, bool):
            raise ValueError(f"graph: expected a bool, got {graph!r}")
        if self.requires_grad:
            self._substep_loop_grad(state_in, state_out, control)
            return
        if graph and self.config.cuda_graph and wp.get_device(self.device).is_cuda:
            key = (id(state_in), id(state_out), id(control))
            entry = self._graphs.get(key)
            if entry is None:
                for module in (_kinematics, _dynamics, _contact, _pd, _integrate):
                    wp.load_module(module, device=self.device)
                with wp.ScopedCapture(device=self.device) as capture:
                    self._substep_loop(state_in, state_out, control)
                # the graph holds the arrays' pointers: keep the objects alive with it
                entry = (capture.graph, state_in, state_out, control)
                self._graphs[key] = entry
            wp.capture_launch(entry[0])
        else:
            self._substep_loop(state_in, state_out, control)

    def _substep_loop(self, state_in: State, state_out: State, control: Control) -> None:
        states = [state_in, *self._substates, state_out]
        for k in range(self.config.steps_per_control):
            self._substep(states[k], states[k + 1], control)
        self._kinematics(state_out)

    def _substep(self, s_in: State, s_out: State, control: Control) -> None:
        if self._levels is not None:
            self._substep_levels(s_in, s_out, control)
            return
        m, sc, dt = self.model, self._scratch, self.config.dt
        self._kinematics(s_in)
        _dynamics.body_forces(m, m.gravity, s_in.body_rot, control.root_wrench, sc.body_f_ext)
        if self.config.contact:
            _contact.ground_contact(m, self.config, dt, s_in.body_pos, s_in.body_rot, s_in.body_vel,
                                    sc.body_f_ext, sc.body_inertia_ext, sc.contact_depth)
        _pd.stable_pd(m, dt, s_in.q, s_in.qd, control.joint_target, sc.tau, sc.joint_inertia)
        _dynamics.aba(m, sc, dt, s_in.q, s_in.qd, s_in.body_rot, s_in.body_vel, sc.tau, sc.joint_inertia,
                      sc.body_f_ext, sc.body_inertia_ext, sc.qdd)
        _integrate.integrate(m, dt, s_in.q, s_in.qd, sc.qdd, s_in.nonfinite, s_out.q, s_out.qd, s_out.nonfinite)

    def _substep_levels(self, s_in: State, s_out: State, control: Control) -> None:
        """``_substep`` with the per-level kernels (``SimConfig.kernel_layout == "levels"``)."""
        m, sc, dt, lv = self.model, self._scratch, self.config.dt, self._levels
        _kinematics.kinematics_levels(m, lv, s_in.q, s_in.qd, s_in.body_pos, s_in.body_rot, s_in.body_vel)
        _kinematics.world_velocities(s_in.body_rot, s_in.body_vel, s_in.body_quat, s_in.body_lin_vel, s_in.body_ang_vel)
        _dynamics.body_forces(m, m.gravity, s_in.body_rot, control.root_wrench, sc.body_f_ext)
        if self.config.contact:
            _contact.ground_contact(m, self.config, dt, s_in.body_pos, s_in.body_rot, s_in.body_vel,
                                    sc.body_f_ext, sc.body_inertia_ext, sc.contact_depth)
        _pd.stable_pd(m, dt, s_in.q, s_in.qd, control.joint_target, sc.tau, sc.joint_inertia)
        _dynamics.aba_levels(m, lv, sc, dt, s_in.q, s_in.qd, s_in.body_rot, s_in.body_vel, sc.tau, sc.joint_inertia,
                             sc.body_f_ext, sc.body_inertia_ext, sc.qdd)
        _integrate.integrate_split(m, dt, s_in.q, s_in.qd, sc.qdd, s_in.nonfinite, s_out.q, s_out.qd, s_out.nonfinite)

    def _substep_loop_grad(self, state_in: State, state_out: State, control: Control) -> None:
        m = self.model
        n, nb, nv = m.num_envs, m.num_bodies, m.nv
        inner = [State.zeros(n, nb, self.device, requires_grad=True) for _ in range(self.config.steps_per_control - 1)]
        states = [state_in, *inner, state_out]
        for k in range(self.config.steps_per_control):
            self._substep_grad(states[k], states[k + 1], control, _Scratch(n, nb, nv, self.device, requires_grad=True))
        s = state_out
        _kinematics.kinematics_levels(m, self._levels, s.q, s.qd, s.body_pos, s.body_rot, s.body_vel)
        _kinematics.world_velocities(s.body_rot, s.body_vel, s.body_quat, s.body_lin_vel, s.body_ang_vel)

    def _substep_grad(self, s_in: State, s_out: State, control: Control, sc: _Scratch) -> None:
        """``_substep`` with the tape-safe kernels, the step's poses in its own scratch ``sc``."""
        m, dt, lv = self.model, self.config.dt, self._levels
        _kinematics.kinematics_levels(m, lv, s_in.q, s_in.qd, sc.body_pos, sc.body_rot, sc.body_vel)
        _dynamics.body_forces(m, m.gravity, sc.body_rot, control.root_wrench, sc.body_f_ext)
        if self.config.contact:
            _contact.ground_contact(m, self.config, dt, sc.body_pos, sc.body_rot, sc.body_vel,
                                    sc.body_f_ext, sc.body_inertia_ext, sc.contact_depth)
        _pd.stable_pd(m, dt, s_in.q, s_in.qd, control.joint_target, sc.tau, sc.joint_inertia)
        _dynamics.aba_levels(m, lv, sc, dt, s_in.q, s_in.qd, sc.body_rot, sc.body_vel, sc.tau, sc.joint_inertia,
                             sc.body_f_ext, sc.body_inertia_ext, sc.qdd)
        _integrate.integrate_split(m, dt, s_in.q, s_in.qd, sc.qdd, s_in.nonfinite, s_out.q, s_out.qd, s_out.nonfinite)

    def _kinematics(self, s: State) -> None:
        _kinematics.kinematics(self.model, s.q, s.qd, s.body_pos, s.body_rot, s.body_vel, s.body_quat,
                               s.body_lin_vel, s.body_ang_vel)

    # -- dynamics without contact or control ----------------------------------------------------
    def forward_dynamics(self, q, qd, tau):
        """Generalized accelerations (k, nv) for generalized forces ``tau`` (k, nv) at ``q`` (k, nq),
        ``qd`` (k, nv): gravity, passive joint damping and armature, no contact, limits or PD
        (MuJoCo's ``qacc`` of ``mj_forward`` with ``qfrc_applied = tau`` and contacts and limits
        disabled). Numpy in, float32 numpy out; torch in (on the model's device), torch out.
        ``tau``'s root entries are a world-frame force at the root origin [N] and a root-frame
        torque [N m], as MuJoCo's free joint; the others joint torques in the child frame [N m].
        """
        m = self.model
        is_torch = torch is not None and isinstance(q, torch.Tensor)
        if torch is not None and not all(isinstance(x, torch.Tensor) == is_torch for x in (qd, tau)):
            raise ValueError("q, qd, tau: expected all numpy arrays or all torch tensors")
        qa = _as_array("q", q, (_rows("q", q), m.nq), self.device)
        k = qa.shape[0]
        qda = _as_array("qd", qd, (k, m.nv), self.device)
        taua = _as_array("tau", tau, (k, m.nv), self.device)
        if k not in self._fd_cache:
            self._fd_cache[k] = (_Scratch(k, m.num_bodies, m.nv, self.device), State.zeros(k, m.num_bodies, self.device))
        sc, st = self._fd_cache[k]
        _copy_into(st.q, qa)
        _copy_into(st.qd, qda)
        _copy_into(sc.tau, taua)
        self._kinematics(st)
        _dynamics.body_forces(m, m.gravity, st.body_rot, sc.root_wrench, sc.body_f_ext)
        _dynamics.aba(m, sc, 0.0, st.q, st.qd, st.body_rot, st.body_vel, sc.tau, sc.joint_inertia,
                      sc.body_f_ext, sc.body_inertia_ext, sc.qdd)
        if is_torch:
            return wp.to_torch(sc.qdd).clone()
        return sc.qdd.numpy().copy()

    # -- diagnostics ----------------------------------------------------------------------------
    def ground_penetration(self, state: State) -> np.ndarray:
        """Deepest penetration of any contact point below the ground per env [m], (N,) float64
        (0 where nothing touches); host computation from ``state``'s body poses (a sync)."""
        m = self.model
        pos = state.body_pos.numpy().astype(np.float64)
        quat = state.body_quat.numpy().astype(np.float64)
        start = m.body_point_start.numpy()
        count = m.body_point_count.numpy()
        pts = m.point_pos.numpy().astype(np.float64)
        rad = m.point_radius.numpy().astype(np.float64)
        depth = np.zeros(pos.shape[0])
        for b in range(m.num_bodies):
            for p in range(start[b], start[b] + count[b]):
                z = (pos[:, b] + rot.quat_rotate(quat[:, b], np.broadcast_to(pts[p], pos[:, b].shape)))[:, 2] - rad[p]
                depth = np.maximum(depth, self.config.ground_height - z)
        return depth

    # -- checks ---------------------------------------------------------------------------------
    def _check_state(self, name: str, s: State) -> None:
        m = self.model
        if not isinstance(s, State):
            raise ValueError(f"{name}: expected a State (from make_state()), got {type(s).__name__}")
        if s.q.shape != (m.num_envs, m.nq) or str(s.q.device) != self.device:
            raise ValueError(f"{name}: expected a State of q shape ({m.num_envs}, {m.nq}) on {self.device}, "
                             f"got {s.q.shape} on {s.q.device}")

    def _check_control(self, c: Control) -> None:
        m = self.model
        if not isinstance(c, Control):
            raise ValueError(f"control: expected a Control (from make_control()), got {type(c).__name__}")
        if c.joint_target.shape != (m.num_envs, m.num_bodies - 1, 4) and m.num_bodies > 1:
            raise ValueError(f"control.joint_target: expected shape ({m.num_envs}, {m.num_bodies - 1}, 4), got {c.joint_target.shape}")
        if c.root_wrench.shape != (m.num_envs, 6):
            raise ValueError(f"control.root_wrench: expected shape ({m.num_envs}, 6), got {c.root_wrench.shape}")
        if str(c.root_wrench.device) != self.device:
            raise ValueError(f"control: expected arrays on {self.device}, got {c.root_wrench.device}")


def _rows(name: str, x) -> int:
    shape = tuple(x.shape) if hasattr(x, "shape") else np.shape(x)
    if len(shape) != 2:
        raise ValueError(f"{name}: expected a 2-D array (k, n), got shape {shape}")
    return int(shape[0])


def _to_numpy(x) -> np.ndarray:
    if torch is not None and isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _copy_into(dst: wp.array, src) -> None:
    if torch is not None and isinstance(src, torch.Tensor):
        wp.to_torch(dst).copy_(src)
    else:
        dst.assign(src)
