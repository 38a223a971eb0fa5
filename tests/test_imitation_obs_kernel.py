"""The observation as one Warp kernel (kernels/observation.py) against the torch version, on CPU."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig
from warp_physdiff.imitation.library import MotionLibrary, ReferenceFrames
from warp_physdiff.imitation.observation import imitation_observation, observation_dim
from warp_physdiff.kernels.observation import imitation_observation_warp
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion

pytestmark = pytest.mark.usefixtures("one_torch_thread")

J = 24
ATOL = 1e-5
"""Absolute tolerance [m, m/s, rad/s, 6D units] of the kernel against the torch observation."""
RTOL = 1e-6
"""Relative tolerance on top (8 float32 ulps): the random entries reach 25 (angular velocity differences);
measured on these inputs: at most 7.6e-6 absolute, on an entry of 18 (4 ulps)."""


def _yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    z = torch.zeros_like(yaw)
    return torch.stack([torch.cos(0.5 * yaw), z, z, torch.sin(0.5 * yaw)], -1)


def _refs(g: torch.Generator, B: int, sim_quat: torch.Tensor) -> ReferenceFrames:
    """Random reference frames; a third of the bodies rotated by nearly 180 degrees from the simulated ones."""
    quat = rot.quat_normalize(torch.randn(B, J, 4, generator=g))
    axis = rot.quat_normalize(torch.randn(B, J, 3, generator=g))  # unit axis (normalise as a 3-vector)
    angle = np.pi - 1e-3 * torch.rand(B, J, generator=g)
    flipped = rot.quat_mul(rot.quat_from_axis_angle(axis, angle), sim_quat)
    quat = torch.where((torch.arange(J) % 3 == 0)[None, :, None], flipped, quat)
    return ReferenceFrames(
        root_pos=torch.zeros(B, 3), root_quat=quat[:, 0], local_quat=quat,
        body_pos=torch.randn(B, J, 3, generator=g) + torch.tensor([0.0, 0.0, 1.0]),
        body_quat=quat, body_lin_vel=3.0 * torch.randn(B, J, 3, generator=g),
        body_ang_vel=5.0 * torch.randn(B, J, 3, generator=g),
        root_ang_vel_local=torch.zeros(B, 3), joint_ang_vel=torch.zeros(B, J - 1, 3))


def _state(g: torch.Generator, B: int):
    """Random simulated bodies; roots facing near +-pi, exactly pi, and tilted near 180 degrees."""
    pos = torch.randn(B, J, 3, generator=g) + torch.tensor([0.0, 0.0, 1.0])
    quat = rot.quat_normalize(torch.randn(B, J, 4, generator=g))
    # roots: yaw within 1e-6 of +-pi or exactly pi, then a small tilt; every fourth env fully random
    yaw = torch.tensor([np.pi, -np.pi + 1e-6, np.pi - 1e-6, np.pi])[torch.arange(B) % 4]
    tilt = rot.quat_from_rotvec(0.3 * torch.randn(B, 3, generator=g))
    root = rot.quat_mul(_yaw_quat(yaw), tilt)
    root = torch.where((torch.arange(B) % 4 == 3)[:, None], quat[:, 0], root)
    # some bodies at nearly 180 degrees about a random axis (w near 0)
    axis = rot.quat_normalize(torch.randn(B, J, 3, generator=g))
    near_pi = rot.quat_from_axis_angle(axis, np.pi - 1e-4 * torch.rand(B, J, generator=g))
    quat = torch.where((torch.arange(J) % 4 == 1)[None, :, None], near_pi, quat)
    quat = torch.cat([root[:, None], quat[:, 1:]], 1)
    return pos, quat, 3.0 * torch.randn(B, J, 3, generator=g), 5.0 * torch.randn(B, J, 3, generator=g)


@pytest.mark.parametrize("B", [1, 4, 17])
@pytest.mark.parametrize("K", [1, 2])
def test_kernel_equals_the_torch_observation(B, K):
    g = torch.Generator().manual_seed(100 * B + K)
    pos, quat, lin, ang = _state(g, B)
    refs = [_refs(g, B, quat) for _ in range(K)]
    expected = imitation_observation(pos, quat, lin, ang, refs)
    got = imitation_observation_warp(pos, quat, lin, ang, refs)
    assert got.shape == (B, observation_dim(K)) and got.dtype == torch.float32
    torch.testing.assert_close(got, expected, rtol=RTOL, atol=ATOL)
    # the observation is not trivially small: the tolerance is far below its entries
    assert expected.abs().max() > 5.0


@pytest.mark.cuda
def test_kernel_equals_the_torch_observation_on_cuda():
    from conftest import cuda_available

    if not cuda_available():
        pytest.skip("needs a CUDA device")
    g = torch.Generator().manual_seed(11)
    B = 64
    cpu = _state(g, B), [_refs(g, B, _state(g, B)[1]) for _ in range(2)]
    pos, quat, lin, ang = (t.cuda() for t in cpu[0])
    refs = [ReferenceFrames(**{f.name: getattr(r, f.name).cuda() for f in dataclasses.fields(r)}) for r in cpu[1]]
    got = imitation_observation_warp(pos, quat, lin, ang, refs)
    assert got.device == pos.device
    torch.testing.assert_close(got.cpu(), imitation_observation(*cpu[0], cpu[1]), rtol=RTOL, atol=ATOL)


def test_kernel_writes_into_a_given_output():
    g = torch.Generator().manual_seed(7)
    pos, quat, lin, ang = _state(g, 3)
    refs = [_refs(g, 3, quat)]
    out = torch.full((3, observation_dim(1)), float("nan"))
    got = imitation_observation_warp(pos, quat, lin, ang, refs, out=out)
    assert got.data_ptr() == out.data_ptr()
    torch.testing.assert_close(out, imitation_observation(pos, quat, lin, ang, refs), rtol=RTOL, atol=ATOL)


def test_kernel_propagates_non_finite_states():
    g = torch.Generator().manual_seed(8)
    pos, quat, lin, ang = _state(g, 2)
    pos[1, 5, 0] = float("nan")
    obs = imitation_observation_warp(pos, quat, lin, ang, [_refs(g, 2, quat)])
    assert torch.isfinite(obs[0]).all() and not torch.isfinite(obs[1]).all()


def test_bad_inputs_raise_naming_the_argument():
    g = torch.Generator().manual_seed(9)
    pos, quat, lin, ang = _state(g, 2)
    refs = [_refs(g, 2, quat)]
    with pytest.raises(ValueError, match=r"body_quat: expected shape \[2, 24, 4\]"):
        imitation_observation_warp(pos, quat[..., :3], lin, ang, refs)
    with pytest.raises(ValueError, match=r"body_pos: expected a float32 tensor"):
        imitation_observation_warp(pos[0], quat, lin, ang, refs)
    with pytest.raises(ValueError, match=r"body_pos: expected shape \[2, 24, 3\]"):
        imitation_observation_warp(pos[:, :23], quat, lin, ang, refs)
    with pytest.raises(ValueError, match=r"body_lin_vel: expected dtype torch.float32"):
        imitation_observation_warp(pos, quat, lin.double(), ang, refs)
    with pytest.raises(ValueError, match=r"body_ang_vel: expected a torch.Tensor"):
        imitation_observation_warp(pos, quat, lin, ang.numpy(), refs)
    with pytest.raises(ValueError, match=r"refs: expected a non-empty list"):
        imitation_observation_warp(pos, quat, lin, ang, [])
    bad = dataclasses.replace(refs[0], body_quat=refs[0].body_quat[:1])
    with pytest.raises(ValueError, match=r"refs\[1\]\.body_quat: expected shape \[2, 24, 4\]"):
        imitation_observation_warp(pos, quat, lin, ang, [refs[0], bad])
    with pytest.raises(ValueError, match=r"out: expected shape \[2, 790\]"):
        imitation_observation_warp(pos, quat, lin, ang, refs, out=torch.empty(2, 1222))
    with pytest.raises(ValueError, match=r"out: expected dtype torch.float32"):
        imitation_observation_warp(pos, quat, lin, ang, refs, out=torch.empty(2, 790, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"out: expected a contiguous tensor"):
        imitation_observation_warp(pos, quat, lin, ang, refs, out=torch.empty(790, 2).t())


# ------------------------------------------------------------------------------------- the env
def _walk(T=40):
    t = np.arange(T) / 30.0
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    y = np.array([0.0, 1.0, 0.0])
    swing = 0.3 * np.sin(2 * np.pi * t)
    q[:, 1] = rot.quat_from_axis_angle(y, -swing)
    q[:, 2] = rot.quat_from_axis_angle(y, swing)
    q[:, 4] = rot.quat_from_axis_angle(y, 0.3 + 0.3 * np.sin(2 * np.pi * t + 1.0))
    q[:, 5] = rot.quat_from_axis_angle(y, 0.3 - 0.3 * np.sin(2 * np.pi * t + 1.0))
    # turning: the heading sweeps through +-pi
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.pi - 0.5 + 1.0 * t)
    root = np.stack([np.cos(t), np.sin(t), np.full(T, 0.93)], -1)
    return Motion(30.0, root, q, name="turn")


@pytest.fixture(scope="module")
def library():
    return MotionLibrary([_walk()])


@pytest.mark.parametrize("K", [1, 2])
def test_env_rollout_with_the_kernel_equals_the_torch_one(library, K):
    cfg = ImitationEnvConfig(seed=5, episode_frames=4, num_future_frames=K)
    envs = [ImitationEnv(library, 3, dataclasses.replace(cfg, observation_kernel=on)) for on in (False, True)]
    obs = [e.reset() for e in envs]
    torch.testing.assert_close(obs[1], obs[0], rtol=RTOL, atol=ATOL)
    g = torch.Generator().manual_seed(K)
    ended = 0
    for step in range(6):
        action = 0.3 * torch.randn(3, 75, generator=g)
        if step == 2:
            for e in envs:  # one simulation gone non-finite: both give it a zero observation
                e.state.torch().q[1, 0] = float("nan")
        out = [e.step(action) for e in envs]
        (o0, r0, te0, tr0, i0), (o1, r1, te1, tr1, i1) = out
        torch.testing.assert_close(o1, o0, rtol=RTOL, atol=ATOL)
        torch.testing.assert_close(i1["final_obs"], i0["final_obs"], rtol=RTOL, atol=ATOL)
        assert torch.equal(r1, r0) and torch.equal(te1, te0) and torch.equal(tr1, tr0)
        ended += int((te0 | tr0).sum())
        if step == 2:
            assert bool(i0["nonfinite"][1]) and (i0["final_obs"][1] == 0).all()
    assert ended >= 3  # resets happened inside the compared steps


def test_default_env_observation_is_the_torch_one_bitwise(library):
    env = ImitationEnv(library, 2, ImitationEnvConfig(seed=1))
    obs = env.reset()
    t = env.state.torch()
    assert torch.equal(obs, imitation_observation(t.body_pos, t.body_quat, t.body_lin_vel, t.body_ang_vel,
                                                  env._future(env.clip, env.frame)))


def test_config_switch_saves_loads_and_checks():
    assert ImitationEnvConfig().observation_kernel is False
    old = dataclasses.asdict(ImitationEnvConfig())
    del old["observation_kernel"]  # a checkpoint saved before the switch existed
    assert ImitationEnvConfig.from_dict(old) == ImitationEnvConfig()
    on = ImitationEnvConfig(observation_kernel=True)
    assert ImitationEnvConfig.from_dict(dataclasses.asdict(on)) == on
    with pytest.raises(ValueError, match="ImitationEnvConfig.observation_kernel: expected a bool"):
        ImitationEnvConfig(observation_kernel=1)


def test_projection_with_the_kernel_matches_the_torch_one():
    # a policy acts on the observation: the kernel's float32 rounding (< 2e-6) reaches the actions;
    # measured: root positions within 3.4e-6 m, joint rotations 1 - |dot| within 2e-11
    from warp_physdiff.imitation.projector import PhysicsProjector
    from warp_physdiff.policy import ActorCritic

    torch.manual_seed(0)
    policy = ActorCritic(observation_dim(1), 75)
    motions = [_walk(T=20)]
    res = [PhysicsProjector(policy, env_config=ImitationEnvConfig(observation_kernel=on)).project_with_info(motions)
           for on in (False, True)]
    a, b = res[0].motions[0], res[1].motions[0]
    assert res[0].success.tolist() == res[1].success.tolist()
    assert np.abs(a.root_pos - b.root_pos).max() < 1e-4
    assert np.abs(np.abs((a.joint_quat * b.joint_quat).sum(-1)) - 1.0).max() < 1e-5
