"""ImitationEnv on the Warp humanoid (CPU): shapes, the reward on the reference, failures, PPO smoke run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from warp_physdiff.imitation.env import ACT_DIM, ImitationEnv, ImitationEnvConfig
from warp_physdiff.imitation.library import MotionLibrary
from warp_physdiff.imitation.reward import imitation_reward
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.policy import Args, train


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _walk(T=40, speed=1.0):
    """A synthetic stride: root forward at ``speed`` m/s, hips swinging +-0.3 rad at 1 Hz, knees bending."""
    t = np.arange(T) / 30.0
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    y = np.array([0.0, 1.0, 0.0])
    swing = 0.3 * np.sin(2 * np.pi * t)
    q[:, 1] = rot.quat_from_axis_angle(y, -swing)  # L_Hip
    q[:, 2] = rot.quat_from_axis_angle(y, swing)  # R_Hip
    q[:, 4] = rot.quat_from_axis_angle(y, 0.3 + 0.3 * np.sin(2 * np.pi * t + 1.0))  # L_Knee
    q[:, 5] = rot.quat_from_axis_angle(y, 0.3 - 0.3 * np.sin(2 * np.pi * t + 1.0))  # R_Knee
    q[:, 16] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), -1.2)  # arms down
    q[:, 17] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), 1.2)
    root = np.stack([speed * t, np.zeros(T), np.full(T, 0.93)], -1)
    return Motion(30.0, root, q, name="walk")


def _still(T=40):
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    return Motion(30.0, np.tile([0.0, 0.0, 0.95], (T, 1)), q, name="still")


@pytest.fixture(scope="module")
def env():
    lib = MotionLibrary([_walk(), _still()])
    return ImitationEnv(lib, num_envs=6, config=ImitationEnvConfig(seed=3))


def test_shapes_dtypes_and_truncation_flags(env):
    obs = env.reset()
    assert obs.shape == (6, 790) and obs.dtype == torch.float32 and env.act_dim == ACT_DIM == 75
    obs, r, term, trunc, info = env.step(torch.zeros(6, 75))
    assert obs.shape == (6, 790) and r.shape == (6,) and r.dtype == torch.float32
    assert term.dtype == torch.bool and trunc.dtype == torch.bool and info["final_obs"].shape == (6, 790)
    assert torch.isfinite(obs).all() and torch.isfinite(r).all()
    assert set(info["log"]) >= {"nonfinite", "terminated", "joint_error_m", "r_pose", "wrench_penalty", "foot_slip_m2_s2",
                                "foot_skate_m_s"}
    assert info["log"]["foot_slip_m2_s2"] >= 0 and "foot_slip_penalty" not in info["log"]  # logged, not in the reward
    assert info["log"]["foot_skate_m_s"] >= 0 and "foot_skate_penalty" not in info["log"]
    with pytest.raises(ValueError, match=r"action: expected shape \[6, 75\]"):
        env.step(torch.zeros(6, 74))


@pytest.mark.parametrize("clip,bound", [(1, 0.97), (0, 0.6)])
def test_first_step_reward_on_the_reference_with_zero_action(env, clip, bound):
    # Zero action = PD targets on the next reference frame, no wrench. Standing still (T-pose):
    # measured 0.983 (the arms sag under gravity). The synthetic walk started mid-stride:
    # measured 0.66-0.80 -- PD alone lags the moving reference (the policy learns the offsets),
    # and the reset lift of 1-3 cm (its feet go 2 cm into the ground) costs position reward.
    env.reset_to(torch.full((6,), clip), torch.tensor([0, 3, 7, 12, 20, 30]))
    _, r, term, _, info = env.step(torch.zeros(6, 75))
    assert not term.any()
    assert r.min().item() > bound, r
    assert info["joint_error"].max().item() < 0.05


def test_reset_state_is_the_reference_with_its_velocities(env):
    env.reset_to(torch.zeros(6, dtype=torch.long), torch.tensor([5, 6, 7, 8, 9, 10]), lift=False)
    ref = env.library.frames(env.clip, env.frame)
    t = env.state.torch()
    torch.testing.assert_close(t.body_pos, ref.body_pos, rtol=0, atol=1e-5)
    torch.testing.assert_close(t.qd, ref.sim_qd(), rtol=0, atol=1e-6)
    # kinematic body velocities from qd agree with finite differences of the positions
    assert (t.body_lin_vel - ref.body_lin_vel).abs().max() < 0.05
    lifted = env.lift(ref)
    assert (lifted >= 0).all()
    # the reward of the simulator's own state (its kinematics) against the reference is 1
    B = env.num_envs
    r, _ = imitation_reward(rot.quat_normalize(t.q[:, 7:].reshape(B, 23, 4)), ref.local_quat[:, 1:],
                            t.qd[:, 6:].reshape(B, 23, 3), ref.joint_ang_vel, t.body_pos, ref.body_pos,
                            t.body_quat, ref.body_quat, torch.zeros(B, 6))
    assert r.min().item() > 1.0 - 1e-4


def test_reset_lifts_a_reference_that_goes_into_the_ground(env):
    env.reset_to(torch.zeros(6, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]), lift=False)
    sunk = env.sim.ground_penetration(env.state)
    assert sunk.min() > 0.001 and sunk.max() > 0.01  # the synthetic walk's feet are in the ground
    env.reset_to(torch.zeros(6, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]))
    assert env.sim.ground_penetration(env.state).max() == 0.0
    t = env.state.torch()
    ref = env.library.frames(env.clip, env.frame)
    lift = t.body_pos[:, 0, 2] - ref.body_pos[:, 0, 2]
    np.testing.assert_allclose(lift.numpy(), sunk + env.config.init_clearance, atol=2e-4)


def test_failures_terminate_and_nonfinite_envs_never_leak(env):
    env.reset_to(torch.zeros(6, dtype=torch.long), torch.full((6,), 4))
    t = env.state.torch()
    t.q[1, 0] += 1.0  # 1 m off the reference: mean joint error > 0.5 m
    t.q[2, 0] = float("nan")  # a simulation gone non-finite
    t.qd[2, 10] = float("inf")
    ep_before = env.episode_count.clone()
    obs, r, term, trunc, info = env.step(torch.zeros(6, 75))
    assert term.tolist() == [False, True, True, False, False, False]
    assert info["nonfinite"].tolist() == [False, False, True, False, False, False]
    assert r[2].item() == 0.0 and torch.isfinite(obs).all() and torch.isfinite(info["final_obs"]).all()
    assert info["log"]["nonfinite"].item() == 1.0
    assert (env.episode_count - ep_before).tolist() == [0, 1, 1, 0, 0, 0]
    assert env.state.torch().nonfinite.sum().item() == 0 and torch.isfinite(env.state.torch().q).all()
    assert r[0].item() > 0.6


@pytest.mark.parametrize("hard_share", [0.0, 0.5])
def test_ppo_smoke_run_and_resume(tmp_path, hard_share):
    lib = MotionLibrary([_walk()])
    args = Args(seed=0, epochs=2, num_steps=4, update_epochs=2, minibatch_size=16, hidden=(32, 32), progress_bar=False)

    def make():
        return ImitationEnv(lib, num_envs=8, config=ImitationEnvConfig(seed=1, hard_start_share=hard_share,
                                                                       termination_distance=0.05))

    res = train(make(), args, run_dir=tmp_path / "run", extra={"env": make().config_dict()})
    assert res.epoch == 2 and res.checkpoint is not None
    assert all(np.isfinite(v) for m in res.metrics for v in m.values())
    assert 0.0 < res.metrics[-1]["charts/mean_reward"] <= 1.0
    more = train(make(), Args(**{**args.__dict__, "epochs": 3}), run_dir=tmp_path / "run", resume=True)
    assert more.epoch == 3 and len(more.metrics) == 1
    straight = train(make(), Args(**{**args.__dict__, "epochs": 3}))
    for a, b in zip(straight.model.state_dict().values(), more.model.state_dict().values()):
        assert torch.equal(a, b)  # the resume on the Warp env is bitwise too


@pytest.mark.cuda
def test_cuda_env_matches_cpu_and_trains():
    from conftest import cuda_available

    if not cuda_available():
        pytest.skip("no CUDA device")
    lib_cpu = MotionLibrary([_walk(), _still()])
    lib_gpu = MotionLibrary([_walk(), _still()], device="cuda:0")
    cpu = ImitationEnv(lib_cpu, num_envs=6, config=ImitationEnvConfig(seed=3))
    gpu = ImitationEnv(lib_gpu, num_envs=6, config=ImitationEnvConfig(seed=3), device="cuda:0")
    oc, og = cpu.reset(), gpu.reset()
    torch.testing.assert_close(og.cpu(), oc, rtol=0, atol=1e-4)
    for _ in range(3):  # the second and third steps replay the captured CUDA graphs
        a = 0.1 * torch.randn(6, 75)
        oc, rc, *_ = cpu.step(a)
        og, rg, *_ = gpu.step(a.cuda())
    torch.testing.assert_close(rg.cpu(), rc, rtol=0, atol=1e-3)
    res = train(gpu, Args(epochs=1, num_steps=4, minibatch_size=24, hidden=(32,), progress_bar=False))
    assert res.epoch == 1 and np.isfinite(res.metrics[0]["charts/mean_reward"])


def test_foot_slip_of_a_sliding_and_a_turning_body(env):
    """ImitationEnv.foot_slip against an independent computation: the synthetic walk's feet go
    1-2 cm into the ground without the reset lift; moved as a rigid body, every foot contact point
    in contact slides at the body's velocity (translation) or at omega x (p - root) (a yaw turn
    about the root); lifted clear, no foot is in contact and the slip is 0."""
    from scipy.spatial.transform import Rotation

    B = env.num_envs
    everyone = torch.ones(B, dtype=torch.bool)
    env.reset_to(torch.zeros(B, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]), lift=False)
    q = env.state.torch().q.clone()
    qd = torch.zeros_like(env.state.torch().qd)
    qd[:, 0:3] = torch.tensor([0.3, -0.4, 0.1])  # root linear velocity, world [m/s]
    env._write_state(env.state, everyone, q, qd)
    torch.testing.assert_close(env.foot_slip(), torch.full((B,), 0.3 ** 2 + 0.4 ** 2), rtol=1e-5, atol=0)

    wz = 1.5  # yaw rate [rad/s]; qd[3:6] is the root's angular velocity in the root frame
    t = env.state.torch()
    root_R = Rotation.from_quat(t.body_quat[:, 0].numpy()[:, [1, 2, 3, 0]])
    qd = torch.zeros_like(qd)
    qd[:, 3:6] = torch.as_tensor(root_R.inv().apply(np.array([0.0, 0.0, wz])), dtype=qd.dtype)
    env._write_state(env.state, everyone, q, qd)
    t = env.state.torch()
    pb, fp = env._point_body.numpy(), env._foot_points.numpy()
    expected = np.zeros(B)
    for b in range(B):
        R = Rotation.from_quat(t.body_quat[b].numpy()[pb[fp]][:, [1, 2, 3, 0]])
        p = t.body_pos[b].numpy()[pb[fp]] + R.apply(env._point_pos[fp].numpy())
        down = p[:, 2] - env._point_radius[fp].numpy() < 0.0
        assert down.any()
        rel = p[down, :2] - t.body_pos[b, 0, :2].numpy()
        expected[b] = (wz ** 2 * (rel ** 2).sum(-1)).mean()
    np.testing.assert_allclose(env.foot_slip().numpy(), expected, rtol=1e-4)

    env.reset_to(torch.zeros(B, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]))  # lifted clear
    assert (env.foot_slip() == 0).all()


def test_foot_skate_matches_the_skate_metrics_contact_rule_and_speeds(env):
    """ImitationEnv.foot_skate against an independent computation: which foot bodies are within
    2 cm comes from the metric's own geometry (warp_physdiff.metrics.foot_contacts on the same
    joints and orientations); a translating body's foot joints move at its velocity; in a yaw turn
    about the root each foot joint moves at wz * its horizontal distance from the root; lifted
    clear (reset lift 5 mm, then raised 3 cm more) no foot counts and the result is 0."""
    from scipy.spatial.transform import Rotation

    from warp_physdiff.body import skeleton
    from warp_physdiff.metrics.physics import foot_contacts

    B = env.num_envs
    everyone = torch.ones(B, dtype=torch.bool)
    env.reset_to(torch.zeros(B, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]), lift=False)
    q = env.state.torch().q.clone()
    q[:, 2] += torch.tensor([0.0, 0.01, 0.015, 0.02, 0.025, 0.03])  # some feet in the 2 cm band, some above it
    wz = 1.5
    qd = torch.zeros_like(env.state.torch().qd)
    env._write_state(env.state, everyone, q, qd)
    t = env.state.torch()
    root_R = Rotation.from_quat(t.body_quat[:, 0].numpy()[:, [1, 2, 3, 0]])
    qd[:, 0:3] = torch.tensor([0.3, -0.4, 0.0])
    qd[:, 3:6] = torch.as_tensor(root_R.inv().apply(np.array([0.0, 0.0, wz])), dtype=qd.dtype)
    env._write_state(env.state, everyone, q, qd)
    t = env.state.torch()
    # the metric's view of the same pose: SMPL order joints and global rotations
    smpl = np.asarray(skeleton.DFS_TO_SMPL)
    joints = np.zeros((B, 24, 3))
    quats = np.zeros((B, 24, 4))
    joints[:, smpl] = t.body_pos.numpy()
    quats[:, smpl] = t.body_quat.numpy()
    near = foot_contacts(joints, quats)  # (B, 4) in FOOT_BODIES order
    assert near.any() and not near.all()  # the offsets leave both kinds
    from warp_physdiff.metrics.physics import FOOT_BODIES
    root = joints[:, 0, :2]
    v = np.array([0.3, -0.4])
    expected = np.zeros(B)
    for b in range(B):
        sp = [np.linalg.norm(v + wz * np.array([-(joints[b, j, 1] - root[b, 1]), joints[b, j, 0] - root[b, 0]]))
              for j in FOOT_BODIES]
        sp = np.asarray(sp)
        expected[b] = sp[near[b]].mean() if near[b].any() else 0.0
    np.testing.assert_allclose(env.foot_skate().numpy(), expected, rtol=1e-4, atol=1e-6)

    env.reset_to(torch.zeros(B, dtype=torch.long), torch.tensor([0, 5, 10, 15, 20, 25]))  # lifted 5 mm
    q = env.state.torch().q.clone()
    q[:, 2] += 0.03
    env._write_state(env.state, everyone, q, qd)
    assert (env.foot_skate() == 0).all()


def test_horizontal_wrench_limit_bounds_only_the_horizontal_force():
    """The applied world force: horizontal components (heading frame) scaled by
    ``wrench_horizontal_force_limit``, the vertical one and the torques by their own bounds."""
    lib = MotionLibrary([_walk(), _still()])
    cfg = ImitationEnvConfig(seed=3, wrench_horizontal_force_limit=50.0)
    env = ImitationEnv(lib, num_envs=2, config=cfg)
    env.reset()
    a = torch.zeros(2, ACT_DIM)
    a[:, 69:75] = torch.tensor([2.0, -0.5, 0.5, 1.0, 1.0, -1.0])  # the first component is clipped to 1
    w = env.apply_action(a)
    assert torch.allclose(w[0], torch.tensor([1.0, -0.5, 0.5, 1.0, 1.0, -1.0]))
    f = env._ctrl.root_wrench[:, :3]
    # the heading rotation is about Z: the horizontal norm and the vertical component are kept
    assert torch.allclose(f[:, :2].norm(dim=-1), torch.full((2,), 50.0 * np.hypot(1.0, 0.5)), atol=1e-3)
    assert torch.allclose(f[:, 2], torch.full((2,), 0.5 * cfg.wrench_force_limit))
    assert torch.allclose(env._ctrl.root_wrench[:, 3:].norm(dim=-1), torch.full((2,), cfg.wrench_torque_limit * 3 ** 0.5))
    # unset, the horizontal bound is wrench_force_limit
    env0 = ImitationEnv(lib, num_envs=2, config=ImitationEnvConfig(seed=3))
    env0.reset()
    env0.apply_action(a)
    assert torch.allclose(env0._ctrl.root_wrench[:, :2].norm(dim=-1), torch.full((2,), 300.0 * np.hypot(1.0, 0.5)), atol=1e-2)
    for bad in (-1.0, "50", True):
        with pytest.raises(ValueError, match="wrench_horizontal_force_limit"):
            ImitationEnvConfig(wrench_horizontal_force_limit=bad)
    # saved configs without the field load with it unset
    d = dataclasses.asdict(ImitationEnvConfig())
    del d["wrench_horizontal_force_limit"]
    assert ImitationEnvConfig.from_dict(d).wrench_horizontal_force_limit is None


def test_down_wrench_limit_bounds_only_the_downward_force():
    """``wrench_down_force_limit`` scales a negative (downward, world -Z) vertical force; an
    upward one, the horizontal ones and the torques keep their bounds."""
    lib = MotionLibrary([_walk(), _still()])
    cfg = ImitationEnvConfig(seed=3, wrench_down_force_limit=40.0)
    env = ImitationEnv(lib, num_envs=2, config=cfg)
    env.reset()
    a = torch.zeros(2, ACT_DIM)
    a[0, 69:75] = torch.tensor([0.5, 0.0, -2.0, 0.0, 0.0, -1.0])  # pressed down (clipped to -1)
    a[1, 69:75] = torch.tensor([0.0, -0.5, 0.75, 1.0, 0.0, 0.0])  # lifted
    env.apply_action(a)
    f = env._ctrl.root_wrench
    assert float(f[0, 2]) == pytest.approx(-40.0, abs=1e-4)
    assert float(f[1, 2]) == pytest.approx(0.75 * cfg.wrench_force_limit, abs=1e-3)
    assert torch.allclose(f[:, :2].norm(dim=-1), torch.tensor([150.0, 150.0]), atol=1e-3)
    assert torch.allclose(f[:, 3:].norm(dim=-1), torch.full((2,), cfg.wrench_torque_limit), atol=1e-4)
    # unset, both directions are bounded by wrench_force_limit
    env0 = ImitationEnv(lib, num_envs=2, config=ImitationEnvConfig(seed=3))
    env0.reset()
    env0.apply_action(a)
    assert float(env0._ctrl.root_wrench[0, 2]) == pytest.approx(-300.0, abs=1e-3)
    for bad in (-1.0, "50", True):
        with pytest.raises(ValueError, match="wrench_down_force_limit"):
            ImitationEnvConfig(wrench_down_force_limit=bad)
    d = dataclasses.asdict(ImitationEnvConfig())
    del d["wrench_down_force_limit"]
    assert ImitationEnvConfig.from_dict(d).wrench_down_force_limit is None


def test_start_segments_cover_every_start_frame_once():
    """Segments of up to 30 start frames per clip hold each (clip, start frame) exactly once;
    ``of`` finds a start's segment and ``sample`` draws only from weighted segments, uniformly
    over their frames."""
    T = [40, 12, 75]  # start frames 39, 11, 74: segments 2 + 1 + 3
    lib = MotionLibrary([_walk(T[0]), _still(T[1]), _walk(T[2], speed=0.5)])
    seg = lib.start_segments(30)
    assert seg.num_segments == 6
    pairs = [(int(c), int(f) + k) for c, f, n in zip(seg.clip, seg.first, seg.count) for k in range(int(n))]
    assert pairs == [(c, f) for c in range(3) for f in range(T[c] - 1)]
    clip = torch.tensor([c for c, _ in pairs])
    frame = torch.tensor([f for _, f in pairs])
    s = seg.of(clip, frame)
    assert torch.equal(seg.clip[s], clip) and bool(((frame >= seg.first[s]) & (frame < seg.first[s] + seg.count[s])).all())
    # all the weight on segment 4 (clip 2, frames 30-59): every draw is there, each frame about as often
    w = torch.zeros(6, dtype=torch.float64)
    w[4] = 0.3
    u = torch.rand(2, 30000, generator=torch.Generator().manual_seed(0))
    c, f = seg.sample(w, u[0], u[1])
    assert bool((c == 2).all()) and int(f.min()) == 30 and int(f.max()) == 59
    hist = torch.bincount(f - 30, minlength=30).double()
    assert float(hist.min()) > 800 and float(hist.max()) < 1200  # 1000 expected
    # two weighted segments in the ratio of their weights
    w[1] = 0.1
    c, f = seg.sample(w, u[0], u[1])
    assert abs(float((c == 0).double().mean()) - 0.25) < 0.02 and bool((f[c == 0] >= 30).all())
    with pytest.raises(ValueError, match="segment_frames"):
        lib.start_segments(0)


def test_hard_starts_draw_from_the_segments_that_terminate():
    """With ``hard_start_share`` 1, an episode that terminates counts for its start segment and the
    envs reset after it start in that segment; the counts decay by the half-life, survive a
    ``state_dict`` round trip, and a share of 0 draws exactly the uniform starts."""
    lib = MotionLibrary([_walk(), _still()])  # 39 start frames each: segments [0-29], [30-38] per clip
    cfg = ImitationEnvConfig(seed=3, hard_start_share=1.0, hard_start_half_life=10.0)
    env = ImitationEnv(lib, num_envs=6, config=cfg)
    S = env.start_segments.num_segments
    assert S == 4 and env.segment_ends.shape == (S,)
    assert env.start_segments.clip.tolist() == [0, 0, 1, 1] and env.start_segments.first.tolist() == [0, 30, 0, 30]
    env.reset_to(torch.tensor([0, 0, 1, 1, 1, 1]), torch.tensor([4, 4, 31, 31, 31, 31]))
    env.state.torch().q[1, 0] += 1.0  # env 1 (clip 0, started at frame 4: segment 0) falls
    _, _, term, trunc, _ = env.step(torch.zeros(6, 75))
    assert term.tolist() == [False, True, False, False, False, False] and not bool(trunc.any())
    assert env.segment_terminations.tolist() == [1.0, 0.0, 0.0, 0.0]
    assert env.segment_ends.tolist() == [1.0, 0.0, 0.0, 0.0]
    # env 1 starts again in segment 0 (the only one that terminated)
    assert int(env.clip[1]) == 0 and 0 <= int(env.frame[1]) < 30 and int(env.episode_step[1]) == 0
    torch.testing.assert_close(env.segment_termination_rate(), torch.tensor([0.5, 0.0, 0.0, 0.0], dtype=torch.float64))
    # the next step decays the counts by 0.5 ** (1 / 10) and adds the new ends (none here)
    saved = env.state_dict()
    env.step(torch.zeros(6, 75))
    torch.testing.assert_close(env.segment_terminations, torch.tensor([0.5 ** 0.1, 0, 0, 0], dtype=torch.float64))
    env.load_state_dict(saved)
    assert env.segment_terminations.tolist() == [1.0, 0.0, 0.0, 0.0]
    del saved["segment_ends"], saved["segment_terminations"]  # a state saved without hard starts
    env.load_state_dict(saved)
    assert float(env.segment_ends.sum()) == 0.0
    # nothing terminated yet: uniform starts; share 0 draws the same starts as the default config
    fresh = ImitationEnv(lib, num_envs=6, config=cfg)
    plain = ImitationEnv(lib, num_envs=6, config=ImitationEnvConfig(seed=3))
    zero = ImitationEnv(lib, num_envs=6, config=ImitationEnvConfig(seed=3, hard_start_share=0.0))
    for e in (fresh, plain, zero):
        e.reset()
    assert torch.equal(fresh.clip, plain.clip) and torch.equal(fresh.frame, plain.frame)
    assert torch.equal(zero.clip, plain.clip) and torch.equal(zero.frame, plain.frame)
    assert "segment_ends" not in plain.state_dict()
    with pytest.raises(ValueError, match="hard_start_share is 0"):
        plain.segment_termination_rate()


@pytest.mark.parametrize("field,bad", [("hard_start_share", -0.1), ("hard_start_share", 1.5), ("hard_start_share", True),
                                       ("hard_start_segment_frames", 0), ("hard_start_segment_frames", 2.5),
                                       ("hard_start_half_life", 0.0)])
def test_hard_start_config_is_checked(field, bad):
    with pytest.raises(ValueError, match=f"ImitationEnvConfig.{field}"):
        ImitationEnvConfig(**{field: bad})


def test_hard_starts_leave_the_excluded_clips_out():
    """Both clips' first segments terminate; with the walk excluded every hard start (share 1)
    goes to the still clip's segment (the walk keeps its counts, which are logged), and the
    other way round."""
    lib = MotionLibrary([_walk(), _still()])
    cfg = ImitationEnvConfig(seed=3, hard_start_share=1.0, hard_start_exclude=("wal*",))
    env = ImitationEnv(lib, num_envs=6, config=cfg)
    env.reset_to(torch.tensor([0, 0, 1, 1, 1, 1]), torch.tensor([4, 4, 4, 4, 31, 31]))
    env.state.torch().q[[1, 2], 0] += 1.0  # env 1 (walk, segment 0) and env 2 (still, segment 2) fall
    _, _, term, _, _ = env.step(torch.zeros(6, 75))
    assert term.tolist() == [False, True, True, False, False, False]
    assert env.segment_terminations.tolist() == [1.0, 0.0, 1.0, 0.0]
    for e in (1, 2):  # both restart in the still clip's first segment
        assert int(env.clip[e]) == 1 and 0 <= int(env.frame[e]) < 30
    other = ImitationEnv(lib, num_envs=6, config=dataclasses.replace(cfg, hard_start_exclude=("still",)))
    other.reset_to(torch.tensor([0, 0, 1, 1, 1, 1]), torch.tensor([4, 4, 4, 4, 31, 31]))
    other.state.torch().q[[1, 2], 0] += 1.0
    other.step(torch.zeros(6, 75))
    for e in (1, 2):  # the still clip excluded: both restart in the walk's first segment
        assert int(other.clip[e]) == 0 and 0 <= int(other.frame[e]) < 30
    with pytest.raises(ValueError, match="ImitationEnvConfig.hard_start_exclude: 'run' matches no clip"):
        ImitationEnv(lib, num_envs=2, config=dataclasses.replace(cfg, hard_start_exclude=("run",)))


@pytest.mark.parametrize("kw, message", [
    ({"hard_start_share": 0.5, "hard_start_exclude": "walk"}, "expected a tuple of clip names or patterns"),
    ({"hard_start_share": 0.5, "hard_start_exclude": ("",)}, "expected a tuple of clip names or patterns"),
    ({"hard_start_exclude": ("walk",)}, "needs hard_start_share > 0"),
])
def test_hard_start_exclude_is_checked(kw, message):
    with pytest.raises(ValueError, match="ImitationEnvConfig.hard_start_exclude") as e:
        ImitationEnvConfig(**kw)
    assert message in str(e.value)
    assert ImitationEnvConfig(hard_start_share=0.5, hard_start_exclude=["walk"]).hard_start_exclude == ("walk",)


@pytest.mark.cuda
def test_cuda_graphed_hard_starts_match_eager():
    """The graphed CUDA step counts the terminations and draws the hard starts as the eager CUDA
    step does, and as the CPU step where Warp has its CPU backend."""
    from conftest import cuda_available

    if not cuda_available():
        pytest.skip("no CUDA device")
    cfg = ImitationEnvConfig(seed=3, hard_start_share=0.5)
    runs = [("cuda:0", cfg), ("cuda:0", dataclasses.replace(cfg, cuda_graph_step=False))]
    try:
        ImitationEnv(MotionLibrary([_still()], device="cpu"), num_envs=1, config=cfg, device="cpu").step(torch.zeros(1, 75))
        runs.append(("cpu", cfg))
    except Exception:  # Warp without its CPU compiler: compare graphed with eager CUDA only
        pass
    envs = [ImitationEnv(MotionLibrary([_walk(), _still()], device=d), num_envs=6, config=c, device=d) for d, c in runs]
    assert envs[0]._graphed is not None and envs[1]._graphed is None
    for k in range(6):
        for e in envs:
            if k % 2 == 0:
                e.state.torch().q[:3, 0] += 1.0  # three envs fall every other step
            e.step(torch.zeros(6, 75, device=e.device))
    g = envs[0]
    assert g.segment_terminations.sum() > 0
    for r in envs[1:]:
        torch.testing.assert_close(g.segment_terminations.cpu(), r.segment_terminations.cpu())
        assert torch.equal(g.clip.cpu(), r.clip.cpu()) and torch.equal(g.frame.cpu(), r.frame.cpu())
