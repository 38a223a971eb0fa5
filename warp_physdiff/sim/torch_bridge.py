"""A ``torch.autograd.Function`` around a simulator rollout: torch losses backpropagate into the
initial state, the PD targets and the root wrench.

:func:`rollout` runs ``T`` control steps of a differentiable :class:`Simulator`
(``Simulator(model, requires_grad=True)``) on a ``wp.Tape`` and returns the states after every
step as torch tensors; ``loss.backward()`` replays the tape. Shapes (``N`` envs, ``B`` bodies,
``nq = 7 + 4 (B - 1)``, ``nv = 6 + 3 (B - 1)``, depth-first body order, layouts as in
:mod:`warp_physdiff.sim.types`):

=================  =================  ====================================================
argument           shape              meaning
=================  =================  ====================================================
``q0``             (N, nq)            initial generalized positions (quaternions w-x-y-z)
``qd0``            (N, nv)            initial generalized velocities
``joint_target``   (T, N, B - 1, 4)   PD targets per control step, w-x-y-z (normalized in
                                      the kernels, so the gradient has no component along
                                      each target quaternion)
``root_wrench``    (T, N, 6)          root force [N] and torque [N m] per control step,
                                      world frame, at the root's centre of mass
=================  =================  ====================================================

Returns :class:`RolloutResult` with ``q`` (T, N, nq), ``qd`` (T, N, nv) and ``body_pos``
(T, N, B, 3) world body-origin positions [m] after each step. Memory: the tape keeps every
integration step's state and work arrays with their gradients (``docs/sim.md``, Gradients).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch
import warp as wp

from .simulator import Simulator
from .types import Control, State

__all__ = ["rollout", "RolloutResult"]


@dataclass
class RolloutResult:
    """States after each control step (torch tensors on the simulator's device).

    Attributes:
        q: generalized positions, (T, N, nq).
        qd: generalized velocities, (T, N, nv).
        body_pos: world position of each body origin [m], (T, N, B, 3).
    """

    q: torch.Tensor
    qd: torch.Tensor
    body_pos: torch.Tensor


def _check(name: str, x, shape: tuple, device: str) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name}: expected a torch tensor of shape {shape}, got {type(x).__name__}")
    if tuple(x.shape) != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {tuple(x.shape)}")
    if not x.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor, got dtype {x.dtype}")
    if str(wp.device_from_torch(x.device)) != device:
        raise ValueError(f"{name}: expected a tensor on the simulator's device {device!r}, got {x.device}")
    return x


def _input(x: torch.Tensor) -> wp.array:
    """A float32 Warp copy of ``x`` that requires grad."""
    return wp.from_torch(x.detach().to(torch.float32).contiguous().clone(), requires_grad=True)


def _on_torch_stream(device: str):
    """On CUDA, run Warp's launches on torch's current stream (ordered with torch's work, no
    host sync); on CPU nothing to do."""
    if wp.get_device(device).is_cuda:
        return wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(torch.device(device))))
    return contextlib.nullcontext()


class _Rollout(torch.autograd.Function):
    @staticmethod
    def forward(ctx, sim: Simulator, q0, qd0, joint_target, root_wrench):
        with _on_torch_stream(sim.device):
            return _Rollout._forward(ctx, sim, q0, qd0, joint_target, root_wrench)

    @staticmethod
    def _forward(ctx, sim: Simulator, q0, qd0, joint_target, root_wrench):
        m = sim.model
        n, nb = m.num_envs, m.num_bodies
        steps = joint_target.shape[0]
        q0_w, qd0_w = _input(q0), _input(qd0)
        tgt_w, wrench_w = _input(joint_target), _input(root_wrench)
        s = State.zeros(n, nb, sim.device, requires_grad=True)
        s.q, s.qd = q0_w, qd0_w
        states = [s]
        tape = wp.Tape()
        with tape:
            for t in range(steps):
                control = Control(joint_target=tgt_w[t], root_wrench=wrench_w[t])
                out = State.zeros(n, nb, sim.device, requires_grad=True)  # a new buffer per step
                sim.step(states[-1], out, control)
                states.append(out)
        ctx.sim_tape = tape
        ctx.sim_device = sim.device
        ctx.sim_arrays = (q0_w, qd0_w, tgt_w, wrench_w, states)
        q = torch.stack([wp.to_torch(x.q) for x in states[1:]])
        qd = torch.stack([wp.to_torch(x.qd) for x in states[1:]])
        pos = torch.stack([wp.to_torch(x.body_pos) for x in states[1:]])
        return q.to(q0.dtype), qd.to(q0.dtype), pos.to(q0.dtype)

    @staticmethod
    def backward(ctx, grad_q, grad_qd, grad_pos):
        with _on_torch_stream(ctx.sim_device):
            return _Rollout._backward(ctx, grad_q, grad_qd, grad_pos)

    @staticmethod
    def _backward(ctx, grad_q, grad_qd, grad_pos):
        q0_w, qd0_w, tgt_w, wrench_w, states = ctx.sim_arrays
        for t, s in enumerate(states[1:]):
            for arr, g in ((s.q, grad_q), (s.qd, grad_qd), (s.body_pos, grad_pos)):
                if g is not None:
                    wp.to_torch(arr.grad).copy_(g[t].reshape(wp.to_torch(arr.grad).shape))
        ctx.sim_tape.backward()
        grads = [wp.to_torch(a.grad).clone() for a in (q0_w, qd0_w, tgt_w, wrench_w)]
        ctx.sim_tape.zero()
        ctx.sim_tape = None
        ctx.sim_arrays = None
        return (None, *grads)


def rollout(sim: Simulator, q0: torch.Tensor, qd0: torch.Tensor, joint_target: torch.Tensor,
            root_wrench: torch.Tensor) -> RolloutResult:
    """Run ``T = joint_target.shape[0]`` control steps from ``(q0, qd0)``, differentiably.

    ``sim`` must be ``Simulator(model, requires_grad=True)``; shapes in the module docstring.
    Gradients flow to every input that requires grad (torch's usual rules); inputs are cast to
    float32 for the simulator and outputs returned in ``q0``'s dtype.
    """
    if not isinstance(sim, Simulator) or not sim.requires_grad:
        raise ValueError("sim: expected a Simulator(model, requires_grad=True)")
    m = sim.model
    n, nb = m.num_envs, m.num_bodies
    if not isinstance(joint_target, torch.Tensor) or joint_target.ndim != 4:
        raise ValueError(f"joint_target: expected a torch tensor (T, {n}, {nb - 1}, 4)")
    steps = joint_target.shape[0]
    if steps < 1:
        raise ValueError("joint_target: expected at least one control step (T >= 1)")
    _check("q0", q0, (n, m.nq), sim.device)
    _check("qd0", qd0, (n, m.nv), sim.device)
    _check("joint_target", joint_target, (steps, n, nb - 1, 4), sim.device)
    _check("root_wrench", root_wrench, (steps, n, 6), sim.device)
    q, qd, pos = _Rollout.apply(sim, q0, qd0, joint_target, root_wrench)
    return RolloutResult(q=q, qd=qd, body_pos=pos)
