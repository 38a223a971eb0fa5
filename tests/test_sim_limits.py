"""Per-axis joint limits in the simulator (``SimConfig.joint_limits``, docs/sim.md "Joint limits")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import warp as wp

from warp_physdiff.body import skeleton
from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation.env import ImitationEnvConfig
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator

KNEE = skeleton.DFS_JOINT_NAMES.index("L_Knee")
FLOAT = dict(gravity=(0.0, 0.0, 0.0), contact=False)


def _knee_lateral(cfg: SimConfig, target: float, steps: int = 45, requires_grad: bool = False):
    """Drive L_Knee about its X axis toward ``target`` [rad] (floating body, no gravity);
    returns the X component of log(q) of the knee per control step and the final qd."""
    wp.init()
    sim = Simulator(Model.from_spec(default_body(), 1, "cpu", cfg), requires_grad=requires_grad)
    a, b, ctl = sim.make_state(), sim.make_state(), sim.make_control()
    sim.reset(a, np.arange(1), sim.model.rest_q()[None].astype(np.float32))
    tgt = ctl.joint_target.numpy()
    tgt[0, KNEE - 1] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.array(target))
    ctl.joint_target.assign(tgt)
    k = 7 + 4 * (KNEE - 1)
    angles = []
    for _ in range(steps):
        if requires_grad:
            b = sim.make_state()
        sim.step(a, b, ctl)
        a, b = b, a
        q = a.q.numpy()[0, k:k + 4].astype(np.float64)
        angles.append(rot.quat_to_rotvec(q / np.linalg.norm(q))[0])
    return np.array(angles), a.qd.numpy()[0]


def _expected(cfg, target):
    """Equilibrium of the PD spring (kp 800, clamped at 500 N m) against the limit spring."""
    kp, lim = 800.0, 500.0
    hi = np.radians(5.625)
    r = (kp * target + cfg.limit_stiffness * hi) / (kp + cfg.limit_stiffness)
    assert kp * (target - r) < lim
    return r


@pytest.mark.parametrize("layout", ["fused", "levels"])
def test_knee_lateral_axis_settles_at_its_limit(layout):
    cfg = SimConfig(kernel_layout=layout, **FLOAT)
    ang, qd = _knee_lateral(cfg, 0.5)
    hi = np.radians(5.625)
    expected = _expected(cfg, 0.5)
    # documented tolerance: within 0.25 deg of the spring equilibrium, < 1 deg beyond the limit
    assert abs(ang[-1] - expected) < np.radians(0.25), (np.degrees(ang[-1]), np.degrees(expected))
    assert ang[-1] - hi < np.radians(1.0)
    assert np.all(np.isfinite(qd)) and np.abs(qd).max() < 0.05
    free, _ = _knee_lateral(dataclasses.replace(cfg, joint_limits=False), 0.5)
    print(f"{layout}: knee X {np.degrees(ang[-1]):.4f} deg (equilibrium {np.degrees(expected):.4f}, "
          f"largest {np.degrees(ang.max()):.4f}); without limits {np.degrees(free[-1]):.4f} deg")
    assert abs(free[-1] - 0.5) < 0.01  # without limits it reaches its target


def test_differentiable_path_enforces_the_limit_like_the_fast_path():
    cfg = SimConfig(**FLOAT)
    fast, _ = _knee_lateral(cfg, 0.5, steps=10)
    grad, _ = _knee_lateral(cfg, 0.5, steps=10, requires_grad=True)
    assert fast[-1] - np.radians(5.625) > 0  # the limit is active over the rollout's end
    np.testing.assert_allclose(grad, fast, atol=2e-5)


def _standing(cfg: SimConfig, steps: int = 30):
    wp.init()
    rng = np.random.default_rng(0)
    sim = Simulator(Model.from_spec(default_body(), 4, "cpu", cfg))
    a, b, ctl = sim.make_state(), sim.make_state(), sim.make_control()
    sim.reset(a, np.arange(4), np.tile(sim.model.rest_q(), (4, 1)).astype(np.float32))
    # small targets: well inside every range (the tightest is the knees' +-5.625 deg)
    vec = rng.uniform(-0.03, 0.03, size=(4, 23, 3))
    ctl.joint_target.assign(rot.quat_from_rotvec(vec).astype(np.float32))
    out = []
    for _ in range(steps):
        sim.step(a, b, ctl)
        a, b = b, a
        out.append(a.q.numpy().copy())
    return np.array(out)


def test_joints_inside_their_ranges_are_bitwise_unaffected():
    on = _standing(SimConfig(joint_limits=True))
    off = _standing(SimConfig(joint_limits=False))
    assert np.all(np.isfinite(on))
    assert np.array_equal(on, off)


def test_humanoid_drop_comes_to_rest_with_limits():
    """Dropped from a tilted T-pose with every PD target 0.4 rad about X and Z (beyond the
    knees' +-5.625 deg, so their limits hold them against the PD): at rest, no NaN."""
    wp.init()
    cfg = SimConfig()
    assert cfg.joint_limits
    sim = Simulator(Model.from_spec(default_body(), 2, "cpu", cfg))
    a, b, ctl = sim.make_state(), sim.make_state(), sim.make_control()
    q = np.tile(sim.model.rest_q(), (2, 1))
    q[:, 2] += 0.3
    q[:, 3:7] = rot.quat_from_axis_angle(np.tile([0.0, 1.0, 0.0], (2, 1)), np.array([0.4, 0.6]))
    sim.reset(a, np.arange(2), q.astype(np.float32))
    ctl.joint_target.assign(np.tile(rot.quat_from_rotvec(np.array([0.4, 0.0, 0.4])), (2, 23, 1)).astype(np.float32))
    for _ in range(75):  # 2.5 s
        sim.step(a, b, ctl)
        a, b = b, a
    s = a.numpy()
    k = 7 + 4 * (KNEE - 1)
    knee = rot.quat_to_rotvec(s["q"][:, k:k + 4].astype(np.float64))
    speed = np.linalg.norm(s["body_lin_vel"], axis=-1).max()
    print("drop with limits: knee rotation vector [deg]", np.degrees(knee).round(3).tolist(), "max speed", speed,
          "penetration", sim.ground_penetration(a).max())
    assert s["nonfinite"].sum() == 0
    assert speed < 1e-2
    assert sim.ground_penetration(a).max() < 2e-3
    assert np.all(np.abs(knee[:, [0, 2]]) < np.radians(5.625 + 1.5))  # held at its limits, not at 23 deg


@pytest.mark.parametrize("stiffness", [1.0e3, 1.0e4, 1.0e5, 1.0e6])
def test_limit_stiffness_sweep_is_stable(stiffness):
    cfg = SimConfig(limit_stiffness=stiffness, **FLOAT)
    ang, qd = _knee_lateral(cfg, 0.5, steps=30)
    print(f"limit_stiffness {stiffness:g}: knee X {np.degrees(ang[-1]):.4f} deg (equilibrium "
          f"{np.degrees(_expected(cfg, 0.5)):.4f}, largest {np.degrees(ang.max()):.4f})")
    assert np.all(np.isfinite(ang)) and np.all(np.isfinite(qd))
    hi = np.radians(5.625)
    # never beyond the static deflection by more than the (damped) overshoot of 1 deg
    assert ang.max() < _expected(cfg, 0.5) + np.radians(1.0)
    assert abs(ang[-1] - _expected(cfg, 0.5)) < np.radians(0.5)
    assert ang[-1] > hi - np.radians(0.5)


def test_config_dict_without_the_key_means_limits_off():
    assert SimConfig().joint_limits is True
    d = dataclasses.asdict(SimConfig())
    assert SimConfig.from_dict(d).joint_limits is True
    del d["joint_limits"]
    assert SimConfig.from_dict(d).joint_limits is False
    env = dataclasses.asdict(ImitationEnvConfig())
    del env["sim"]["joint_limits"]
    assert ImitationEnvConfig.from_dict(env).sim.joint_limits is False
    assert ImitationEnvConfig.from_dict(dataclasses.asdict(ImitationEnvConfig())).sim.joint_limits is True
    with pytest.raises(ValueError, match="limit_stiffness"):
        SimConfig(limit_stiffness=-1.0)
    with pytest.raises(ValueError, match="joint_limits"):
        SimConfig(joint_limits="yes")


def test_configs_saved_before_limits_run_without_them():
    import json
    from importlib import resources
    cfg = json.loads(resources.files("warp_physdiff").joinpath("assets/imitation/config.json").read_text())
    # the shipped policy (trained with limits since epoch 198) says so explicitly
    assert ImitationEnvConfig.from_dict(cfg["env"]).sim.joint_limits is cfg["env"]["sim"]["joint_limits"]
    old = dict(cfg["env"], sim={k: v for k, v in cfg["env"]["sim"].items() if k != "joint_limits"})
    assert ImitationEnvConfig.from_dict(old).sim.joint_limits is False  # saved before limits existed


def test_gradient_through_an_active_limit_matches_finite_differences():
    """d (final knee X angle) / d (its PD target angle) on the tape while the knee stays beyond
    its +-5.625 deg limit (start 0.15 rad, target 0.5 rad; 2 control steps, no gravity)."""
    import torch

    from warp_physdiff.sim.torch_bridge import rollout

    wp.init()
    sim = Simulator(Model.from_spec(default_body(), 1, "cpu", SimConfig(**FLOAT)), requires_grad=True)
    k = 7 + 4 * (KNEE - 1)
    q0 = sim.model.rest_q()
    q0[k:k + 4] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.array(0.15))
    q0 = torch.tensor(q0[None], dtype=torch.float32)
    qd0 = torch.zeros(1, sim.model.nv)
    wrench = torch.zeros(2, 1, 6)

    def angle(theta):
        tgt = torch.zeros(2, 1, 23, 4)
        tgt[..., 0] = 1.0
        tgt = tgt.clone()
        tgt[:, 0, KNEE - 1] = torch.stack([torch.cos(theta / 2), torch.sin(theta / 2), torch.zeros(()), torch.zeros(())])
        r = rollout(sim, q0, qd0, tgt, wrench)
        quats = r.q[:, 0, k:k + 4]
        return 2.0 * torch.atan2(quats[:, 1], quats[:, 0])  # (2,) knee X angle after each step

    theta = torch.tensor(0.5, requires_grad=True)
    path = angle(theta)
    assert torch.all(path > np.radians(5.625))  # beyond the limit throughout: smooth
    path[-1].backward()
    h = 1e-2
    with torch.no_grad():
        fd = (angle(torch.tensor(0.5 + h))[-1] - angle(torch.tensor(0.5 - h))[-1]) / (2 * h)
    print("d knee / d target through the limit: autodiff", theta.grad.item(), "fd", fd.item())
    assert fd.item() > 0
    assert abs(theta.grad.item() - fd.item()) <= 0.02 * abs(fd.item())
