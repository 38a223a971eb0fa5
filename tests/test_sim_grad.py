"""Gradients through simulator rollouts (``wp.Tape`` and the torch bridge) against central
finite differences of the same float32 simulator.

Rollouts are 2 control steps (8 integration steps) of the humanoid. Finite-difference steps are
chosen so that the float32 rounding of the outputs (about 6e-8 relative) divided by the step
stays below 0.1% of the derivative, and small enough that the dynamics are smooth over it
(two step sizes agree, see docs/sim.md). Tolerance: 2% of each entry plus 0.2% of the largest
entry (for entries that are zero up to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp

from warp_physdiff.body import skeleton
from warp_physdiff.body.spec import default_body
from warp_physdiff.sim import Control, Model, SimConfig, Simulator, State
from warp_physdiff.sim.torch_bridge import rollout

STEPS = 2
SMOOTH_CONTACT = SimConfig(contact_stiffness=2.0e4, contact_damping=200.0, friction_vel_eps=1.0)
"""The smooth-contact regime of docs/sim.md (softer springs, viscous friction below 1 m/s)."""
REGIMES = {"no_contact": SimConfig(contact=False), "smooth_contact": SMOOTH_CONTACT}


def _close(grad, fd):
    grad, fd = np.asarray(grad, dtype=np.float64), np.asarray(fd, dtype=np.float64)
    tol = 0.02 * np.abs(fd) + 2e-3 * np.abs(fd).max()
    assert np.abs(fd).max() > 0
    assert np.all(np.abs(grad - fd) <= tol), np.c_[grad, fd]


def _start(model, regime, rng):
    """Contacts off: a random pose in the air; smooth contact: the rest pose pressed 4 mm into
    the ground (every foot point stays in contact over the rollout)."""
    q = model.rest_q()
    qd = np.zeros(model.nv)
    if regime == "no_contact":
        quats = np.tile([1.0, 0, 0, 0], (23, 1)) + rng.normal(size=(23, 4)) * 0.15
        q[7:] = (quats / np.linalg.norm(quats, axis=1, keepdims=True)).ravel()
        qd = rng.normal(size=model.nv) * 0.3
    else:
        q[2] -= 0.004
    return q.astype(np.float32), qd.astype(np.float32)


@pytest.fixture(scope="module")
def sims():
    wp.init()
    return {name: Simulator(Model.from_spec(default_body(), 1, "cpu", cfg), requires_grad=True)
            for name, cfg in REGIMES.items()}


def test_differentiable_path_matches_the_fast_path():
    """The fused kernels, the per-level kernels (``kernel_layout="levels"``) and the
    differentiable path give the same rollout."""
    cfg = SimConfig()
    model = Model.from_spec(default_body(), 3, "cpu", cfg)
    levels = Simulator(Model.from_spec(default_body(), 3, "cpu", SimConfig(kernel_layout="levels")))
    fast, diff = Simulator(model), Simulator(model, requires_grad=True)
    rng = np.random.default_rng(0)
    q = np.tile(model.rest_q(), (3, 1))
    q[:, 2] += np.array([0.0, 0.05, -0.003])
    qd = rng.normal(size=(3, model.nv)) * 0.3
    out = []
    for sim in (fast, diff, levels):
        a = sim.make_state()
        sim.reset(a, np.arange(3), q, qd)
        c = sim.make_control()
        for _ in range(3):
            b = sim.make_state()
            sim.step(a, b, c)
            a = b
        out.append(a.numpy())
    # the same arithmetic in another order (per-level launches, atomic sums): float32 rounding,
    # amplified by the stiff default contact of the env pressed into the ground
    for other in out[1:]:
        for key in ("q", "qd", "body_pos", "body_quat", "body_lin_vel", "body_ang_vel", "nonfinite"):
            np.testing.assert_allclose(other[key], out[0][key], atol=1e-3 * max(np.abs(out[0][key]).max(), 1e-3), err_msg=key)
    with pytest.raises(ValueError, match="kernel_layout"):
        SimConfig(kernel_layout="per-body")


@pytest.mark.parametrize("regime", list(REGIMES))
def test_tape_root_height_wrt_initial_root_velocity(sims, regime):
    sim = sims[regime]
    q0, qd0 = _start(sim.model, regime, np.random.default_rng(1))

    def final_height(qd):
        a = sim.make_state()
        a.q.assign(q0[None])
        a.qd.assign(qd[None].astype(np.float32))
        first = a
        c = sim.make_control()
        tape = wp.Tape()
        with tape:
            for _ in range(STEPS):
                b = State.zeros(1, sim.model.num_bodies, "cpu", requires_grad=True)
                sim.step(a, b, c)
                a = b
        return tape, first, a

    tape, first, last = final_height(qd0)
    seed = np.zeros((1, sim.model.nq), dtype=np.float32)
    seed[0, 2] = 1.0
    tape.backward(grads={last.q: wp.array(seed, device="cpu")})
    grad = first.qd.grad.numpy()[0, :6].copy()
    def fd(h):
        out = []
        for i in range(6):
            p, m = qd0.copy(), qd0.copy()
            p[i] += h
            m[i] -= h
            out.append((final_height(p)[2].q.numpy()[0, 2] - final_height(m)[2].q.numpy()[0, 2]) / (2 * h))
        return np.array(out)

    fd_h, fd_h3 = fd(1e-2), fd(1e-2 / 3)
    print(regime, "d z / d root velocity: tape", grad, "fd (h = 1e-2)", fd_h, "fd (h / 3)", fd_h3)
    # smooth over the step: a third of it gives the same derivative, up to the float32 rounding
    # of the height (about 1 m) divided by the smaller step
    noise = 2 * np.spacing(np.float32(1.0)) / (2 * 1e-2 / 3)
    np.testing.assert_allclose(fd_h3, fd_h, rtol=0.02, atol=noise)
    _close(grad, fd_h)


def _targets(theta: torch.Tensor, joint: int) -> torch.Tensor:
    """(STEPS, 1, 23, 4) identity targets except ``joint``'s: a rotation of ``theta`` [rad]
    about its child-frame Z axis."""
    tgt = torch.zeros(STEPS, 1, 23, 4)
    tgt[..., 0] = 1.0
    rotq = torch.stack([torch.cos(theta / 2), torch.zeros(()), torch.zeros(()), torch.sin(theta / 2)])
    tgt = tgt.clone()
    tgt[:, 0, joint - 1] = rotq
    return tgt


@pytest.mark.parametrize("regime", list(REGIMES))
def test_final_joint_angle_wrt_pd_target(sims, regime):
    sim = sims[regime]
    q0, qd0 = _start(sim.model, regime, np.random.default_rng(2))
    q0, qd0 = torch.tensor(q0[None]), torch.tensor(qd0[None])
    results = []
    for name in ("L_Elbow", "R_Knee"):
        joint = skeleton.DFS_JOINT_NAMES.index(name)
        k = 7 + 4 * (joint - 1)
        wrench = torch.zeros(STEPS, 1, 6)

        def angle(theta):
            r = rollout(sim, q0, qd0, _targets(theta, joint), wrench)
            quat = r.q[-1, 0, k:k + 4]
            return 2.0 * torch.atan2(quat[3], quat[0])  # rotation about the joint's Z axis

        theta = torch.tensor(0.4, requires_grad=True)
        angle(theta).backward()
        h = 1e-2
        with torch.no_grad():
            fd = (angle(torch.tensor(0.4 + h)) - angle(torch.tensor(0.4 - h))) / (2 * h)
        results.append((theta.grad.item(), fd.item()))
    print(regime, "d angle / d target (L_Elbow, R_Knee): (autodiff, fd)", results)
    _close([g for g, _ in results], [f for _, f in results])


@pytest.mark.parametrize("regime", list(REGIMES))
def test_tracking_loss_wrt_root_wrench(sims, regime):
    sim = sims[regime]
    q0, qd0 = _start(sim.model, regime, np.random.default_rng(3))
    q0, qd0 = torch.tensor(q0[None]), torch.tensor(qd0[None])
    tgt = _targets(torch.tensor(0.0), 1)
    rng = np.random.default_rng(4)
    with torch.no_grad():  # reference: the unforced rollout's body positions, displaced
        ref = rollout(sim, q0, qd0, tgt, torch.zeros(STEPS, 1, 6)).body_pos
        ref = ref + torch.tensor(rng.normal(size=ref.shape) * 0.05, dtype=torch.float32)

    def loss(wrench):
        r = rollout(sim, q0, qd0, tgt, wrench)
        return ((r.body_pos - ref) ** 2).sum()

    w0 = torch.tensor(rng.normal(size=(STEPS, 1, 6)) * 20.0, dtype=torch.float32, requires_grad=True)
    loss(w0).backward()
    grad = w0.grad.numpy().reshape(-1)
    h = 20.0
    fd = []
    for i in range(grad.size):
        e = torch.zeros(STEPS * 6)
        e[i] = h
        e = e.reshape(STEPS, 1, 6)
        with torch.no_grad():
            fd.append(((loss(w0 + e) - loss(w0 - e)) / (2 * h)).item())
    print(regime, "d tracking loss / d root wrench: autodiff", grad, "fd", np.array(fd))
    _close(grad, fd)


def test_torch_bridge_directional_derivatives(sims):
    """Every input at once: <grad, v> against (L(x + h v) - L(x - h v)) / 2h for random v."""
    sim = sims["smooth_contact"]
    q0, qd0 = _start(sim.model, "smooth_contact", np.random.default_rng(5))
    x = {
        "q0": torch.tensor(q0[None]),
        "qd0": torch.tensor(qd0[None]),
        "joint_target": _targets(torch.tensor(0.2), 5),
        "root_wrench": torch.zeros(STEPS, 1, 6),
    }
    w = torch.linspace(0.5, 1.5, 24)[None, None, :, None]

    def loss(inp):
        r = rollout(sim, inp["q0"], inp["qd0"], inp["joint_target"], inp["root_wrench"])
        return (w * r.body_pos[-1:]).sum() + 0.1 * (r.qd[-1] ** 2).sum()

    leaf = {k: v.clone().requires_grad_(True) for k, v in x.items()}
    loss(leaf).backward()
    rng = np.random.default_rng(6)
    scale = {"q0": 1e-3, "qd0": 1e-2, "joint_target": 1e-2, "root_wrench": 10.0}
    got, want = [], []
    for _ in range(3):
        v = {k: torch.tensor(rng.normal(size=t.shape), dtype=torch.float32) * scale[k] for k, t in x.items()}
        v["q0"][:, :3] = 0.0  # positions: exact in float32 only for small root moves; keep quats
        got.append(sum((leaf[k].grad * v[k]).sum().item() for k in x))
        with torch.no_grad():
            lp = loss({k: x[k] + v[k] for k in x})
            lm = loss({k: x[k] - v[k] for k in x})
        want.append((lp - lm).item() / 2)
    print("directional derivatives: autodiff", got, "fd", want)
    _close(got, want)


def test_rollout_rejects_bad_input(sims):
    sim = sims["no_contact"]
    q0 = torch.zeros(1, 99)
    with pytest.raises(ValueError, match="qd0"):
        rollout(sim, q0, torch.zeros(1, 74), torch.zeros(STEPS, 1, 23, 4), torch.zeros(STEPS, 1, 6))
    with pytest.raises(ValueError, match="root_wrench"):
        rollout(sim, q0, torch.zeros(1, 75), torch.zeros(STEPS, 1, 23, 4), torch.zeros(STEPS + 1, 1, 6))
    with pytest.raises(ValueError, match="requires_grad"):
        rollout(Simulator(sim.model), q0, torch.zeros(1, 75), torch.zeros(STEPS, 1, 23, 4), torch.zeros(STEPS, 1, 6))
    with pytest.raises(ValueError, match="requires_grad"):
        Simulator(sim.model, requires_grad=1)
    assert isinstance(sim.make_control(), Control)
