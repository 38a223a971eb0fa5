"""The projection's control-step loop makes no host syncs (CPU), and its CUDA-graph replay
matches the eager loop (CUDA)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import cuda_available
from test_imitation_env import _still, _walk
from test_imitation_graph_step import no_host_sync
from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation.env import ImitationEnvConfig
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.imitation.tracking import TrackingLoop, track_clips
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.policy import ActorCritic

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _jump(T: int = 10) -> Motion:
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    root = np.tile([0.0, 0.0, 0.95], (T, 1))
    root[5:, 0] += 2.0  # the reference teleports 2 m at frame 5: a failure and a reset there
    return Motion(30.0, root, q, name="jump")


@pytest.mark.parametrize("residual", [True, False])
def test_the_control_step_makes_no_host_sync(monkeypatch, residual):
    torch.manual_seed(0)
    policy = ActorCritic(790, 75, hidden=(16,))
    loop = TrackingLoop([_jump(), _walk(T=10), _still(T=6)], policy, ImitationEnvConfig(), default_body(), "cpu",
                        residual=residual)
    loop.step()  # the first step loads the Warp modules
    with pytest.raises(ValueError, match="expected all 9 steps done"):
        loop.result()
    with no_host_sync(monkeypatch):
        for _ in range(8):
            loop.step()
    with pytest.raises(ValueError, match="all 9 steps are done"):
        loop.step()
    roll = loop.result()
    assert roll.failed_frames[0][0] == 5  # the failure check and the reset ran under the guard
    assert [m.num_frames for m in roll.simulated] == [10, 10, 6]
    assert all(np.isfinite(m.root_pos).all() for m in roll.simulated)


def test_zero_action_loop_makes_no_host_sync(monkeypatch):
    loop = TrackingLoop([_jump(T=8)], None, ImitationEnvConfig(), default_body(), "cpu")
    loop.step()
    with no_host_sync(monkeypatch):
        for _ in range(6):
            loop.step()
    assert loop.result().failed_frames[0][0] == 5


def test_cuda_graph_is_ignored_on_cpu():
    torch.manual_seed(1)
    policy = ActorCritic(790, 75, hidden=(16,))
    ins = [_jump(T=8), _walk(T=8)]
    rolls = [track_clips(ins, policy, ImitationEnvConfig(), default_body(), "cpu", cuda_graph=g) for g in (False, True)]
    for a, b in zip(*(r.simulated for r in rolls)):
        assert np.array_equal(a.root_pos, b.root_pos) and np.array_equal(a.joint_quat, b.joint_quat)
    assert TrackingLoop(ins, policy, ImitationEnvConfig(), default_body(), "cpu", cuda_graph=True).graphs is None
    assert ProjectorConfig().cuda_graph is True and ProjectorConfig().observation_kernel is True
    with pytest.raises(ValueError, match="ProjectorConfig.cuda_graph: expected a bool"):
        ProjectorConfig(cuda_graph=1)
    with pytest.raises(ValueError, match="cuda_graph: expected a bool"):
        TrackingLoop(ins, None, ImitationEnvConfig(), default_body(), "cpu", cuda_graph="yes")


@pytest.mark.cuda
@pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")
def test_graphed_projection_matches_the_eager_one_on_cuda():
    import sys

    from conftest import REPO

    sys.path.insert(0, str(REPO / "benchmarks"))
    from projection_graph_check import compare_projection

    # 8 motions of 40 frames at 20 fps (60 control steps), a small random policy that makes the
    # humanoid fail, so resets happen inside the graph; the graph replays the eager kernels, so
    # the results agree bitwise in practice: tolerance 1e-5 [m, quaternion components], failure
    # frames exactly equal
    r = compare_projection("cuda:0", batch=8, frames=40, hidden=(64, 64))
    print(r)
    assert r["failed_frames_equal"] and r["failures"] > 0
    for k in ("root_pos", "joint_quat", "joint_error"):
        assert r[k] <= 1e-5, (k, r[k])
    # zero actions are graphed too; the projector keeps its loop for the next batch of the same
    # lengths (no new capture) and still agrees with the eager projection
    graphed = PhysicsProjector(None, device="cuda:0", config=ProjectorConfig(cuda_graph=True))
    eager = PhysicsProjector(None, device="cuda:0", config=ProjectorConfig(cuda_graph=False))
    graphed.project([_walk(T=12), _jump(T=12)])
    loop = graphed._loop
    assert loop is not None and loop.graphs.num_graphs == 2
    second = [_jump(T=12), _walk(T=12)]
    g, e = graphed.project_with_info(second), eager.project_with_info(second)
    assert graphed._loop is loop and loop.graphs.num_graphs == 2
    assert eager._loop is not None and eager._loop.graphs is None  # the eager loop is kept too
    assert g.failed_frames == e.failed_frames and g.failed_frames[0][:1] == [5]
    for a, b in zip(g.motions, e.motions):
        assert np.abs(a.root_pos - b.root_pos).max() <= 1e-5
        assert np.abs(a.joint_quat - b.joint_quat).max() <= 1e-5


def _two_observation_rollout(motions, policy, residual=True):
    """The tracking loop as written before: ``step_no_reset``'s own observation, a second one for
    the envs reset; returns the recorded ``q`` ``[T, B, nq]`` and failures ``[T, B]``."""
    from warp_physdiff.imitation.env import ImitationEnv
    from warp_physdiff.imitation.library import MotionLibrary

    body = default_body()
    n = len(motions)
    env = ImitationEnv(MotionLibrary(motions, offsets=body.offsets), num_envs=n, body=body)
    clips = torch.arange(n)
    obs = env.reset_to(clips, torch.zeros(n, dtype=torch.int64), lift=True)
    T = max(m.num_frames for m in motions)
    q_rec, fail_rec = [env.state.torch().q.clone()], [torch.zeros(n, dtype=torch.bool)]
    for t in range(1, T):
        action = policy.act(obs) if policy is not None else torch.zeros(n, 75)
        if not residual:
            action = torch.cat([action[:, :69], torch.zeros_like(action[:, 69:])], -1)
        obs, _, terminated, _, _ = env.step_no_reset(action)
        fail = terminated & (t < env.library.clip_length)
        env.reset_envs(fail, clips, torch.full((n,), t), lift=True)
        obs = torch.where(fail[:, None], env.observation(), obs)
        q_rec.append(env.state.torch().q.clone())
        fail_rec.append(fail)
    return torch.stack(q_rec), torch.stack(fail_rec)


@pytest.mark.parametrize("residual", [True, False])
def test_one_observation_per_step_gives_the_same_rollout(residual):
    # the loop observes once, after the resets; bitwise the same as observing in step_no_reset
    # and again for the envs reset (failures at the jump and, with random weights, elsewhere)
    torch.manual_seed(2)
    policy = ActorCritic(790, 75, hidden=(32,))
    ins = [_jump(T=12), _walk(T=14), _still(T=7)]
    q_ref, fail_ref = _two_observation_rollout(ins, policy, residual)
    loop = TrackingLoop(ins, policy, ImitationEnvConfig(), default_body(), "cpu", residual=residual)
    loop.run()
    assert fail_ref.any() and torch.equal(loop.fail_rec, fail_ref)
    assert torch.equal(loop.q_rec, q_ref)


def test_step_without_observation_matches_the_step():
    from warp_physdiff.imitation.env import ImitationEnv
    from warp_physdiff.imitation.library import MotionLibrary

    lib = MotionLibrary([_walk(T=10), _jump(T=10)])
    envs = [ImitationEnv(lib, num_envs=2) for _ in range(2)]
    for e in envs:
        e.reset_to(torch.arange(2), torch.tensor([0, 4]))
    a = 0.3 * torch.randn(2, 75, generator=torch.Generator().manual_seed(0))
    full = envs[0]._step_no_reset(a, sim_graph=True)
    bare = envs[1]._step_no_reset(a, sim_graph=True, observe=False)
    assert bare[0] is None and bare[2][1] and full[2][1]  # the jump frame terminates
    for x, y in zip(full[1:4], bare[1:4]):
        assert torch.equal(x, y)
    assert torch.equal(full[4]["joint_error"], bare[4]["joint_error"])
    assert torch.equal(envs[0].state.torch().q, envs[1].state.torch().q)


def test_the_control_step_rebinds_only_what_the_graphs_keep():
    # a graph replays the captured step on fixed tensors: the loop's inputs and records must be
    # updated in place (never rebound), and the env may rebind only what EnvGraphs carries
    from warp_physdiff.imitation.graph_step import STEP_REBINDS, attribute_snapshot, rebound_attributes

    torch.manual_seed(0)
    loop = TrackingLoop([_jump(T=8), _walk(T=8)], ActorCritic(790, 75, hidden=(8,)), ImitationEnvConfig(),
                        default_body(), "cpu")
    loop.step()
    for _ in range(5):  # the jump at frame 5 resets inside one of these
        env_before = attribute_snapshot(loop.env)
        loop_before = {k: v for k, v in vars(loop).items() if isinstance(v, torch.Tensor)}
        loop._control_step(sim_graph=False)
        assert rebound_attributes(loop.env, env_before) <= STEP_REBINDS
        assert {k for k, v in loop_before.items() if getattr(loop, k) is not v} == set()
    assert bool(loop.fail_rec[5, 0])


def test_a_restarted_loop_tracks_like_a_new_one():
    # the projector keeps its graphed loop and restarts it on the next batch of the same
    # lengths: the reference data is copied in place; the rollout must be the one a new loop gives
    torch.manual_seed(3)
    policy = ActorCritic(790, 75, hidden=(16,))
    first = [_jump(T=10), _walk(T=12)]
    second = [_walk(T=10), _jump(T=12)]
    loop = TrackingLoop(first, policy, ImitationEnvConfig(), default_body(), "cpu")
    loop.run()
    assert loop.lengths_match(second) and not loop.lengths_match(second[::-1])
    loop.restart(second)
    restarted = loop.run()
    fresh = TrackingLoop(second, policy, ImitationEnvConfig(), default_body(), "cpu").run()
    for a, b in zip(restarted.simulated, fresh.simulated):
        assert np.array_equal(a.root_pos, b.root_pos) and np.array_equal(a.joint_quat, b.joint_quat)
    assert [list(f) for f in restarted.failed_frames] == [list(f) for f in fresh.failed_frames]
    assert list(fresh.failed_frames[1])[:1] == [5]  # the jump failed and was reset in both
    with pytest.raises(ValueError, match="expected 2 motions of lengths"):
        loop.restart(second[:1])
