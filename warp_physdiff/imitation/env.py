""":class:`ImitationEnv`: many humanoids on one device, each tracking a reference clip.

The env PPO trains (:mod:`warp_physdiff.policy`'s interface: ``reset``, ``step``, ``num_envs``,
``obs_dim``, ``act_dim``, ``device``, ``info["final_obs"]``, ``state_dict``).

Episodes
--------
Each episode starts at a random (clip, frame) of the :class:`MotionLibrary` (counter-based per
env and episode, see there) with *reference-state initialisation*: the simulated state is the
reference frame, with its finite-difference velocities, lifted straight up just enough that no
contact point is below the ground (plus ``init_clearance``). The policy acts at 30 Hz; the
simulator integrates at ``1 / (60 substeps)`` s.

* **terminated** (a failure): the mean joint position error to the reference exceeds
  ``termination_distance`` (0.5 m), or the env's simulation became non-finite (NaN/inf; counted
  in ``info["log"]["nonfinite"]``, its reward set to 0 and its observation to 0, so it never
  poisons the batch or the running statistics);
* **truncated**: the episode reached ``episode_frames`` (the 32-frame training horizon) or the
  reference clip's last frame; PPO bootstraps these from ``info["final_obs"]``.

Ended envs are reset inside :meth:`ImitationEnv.step` (every env's reset state is computed each
step and selected with a mask, so the step never synchronises with the host).

Action (``act_dim = 75``)
-------------------------
* ``action[:, :69]``: 23 rotation vectors (depth-first bodies 1..23) times ``action_scale`` [rad],
  applied as offsets on the next reference frame's local rotations,
  ``target_j = r_ref_j(t+1) exp(a_j)`` (in the child frame): the PD targets;
* ``action[:, 69:75]``: the residual root wrench, clipped to [-1, 1] and scaled by
  ``wrench_force_limit`` [N] (3 force components; the two horizontal ones by
  ``wrench_horizontal_force_limit`` when it is set, the downward part of the vertical one by
  ``wrench_down_force_limit`` when that is) and ``wrench_torque_limit`` [N m] (3 torque
  components), given in the root's heading frame and rotated to the world for the simulator.

Reward: :func:`warp_physdiff.imitation.reward.imitation_reward` against the reference frame the
step reaches. Observation: :func:`warp_physdiff.imitation.observation.imitation_observation`
(torch operators), or with ``observation_kernel`` the same in one Warp launch
(:func:`warp_physdiff.kernels.observation.imitation_observation_warp`); every observation of the
env goes through :meth:`ImitationEnv.observation`.
"""

from __future__ import annotations

import dataclasses
import fnmatch
from dataclasses import dataclass, field

import numpy as np
import torch
import warp as wp

from ..body import skeleton
from ..body.spec import BodySpec, default_body
from ..kernels.observation import imitation_observation_warp
from ..motion import rotations as rot
from ..sim import Model, SimConfig, Simulator
from .graph_step import GraphedStep
from .library import MotionLibrary, ReferenceFrames, hash_uniform
from .observation import imitation_observation, observation_dim
from .reward import RewardConfig, imitation_reward

__all__ = ["ImitationEnvConfig", "ImitationEnv", "ACT_DIM", "NUM_JOINT_ACTIONS"]

NUM_JOINT_ACTIONS = 69
"""Rotation-vector offsets: 23 ball joints x 3."""
ACT_DIM = NUM_JOINT_ACTIONS + 6
"""Joint offsets plus the 6-D residual root wrench."""


@dataclass(frozen=True)
class ImitationEnvConfig:
    """Settings of :class:`ImitationEnv`."""

    episode_frames: int = 32
    """training horizon: episodes are truncated after this many policy steps"""
    num_future_frames: int = 1
    """reference frames in the observation (the next ones)"""
    action_scale: float = 0.5
    """joint-offset action units [rad] (ours: the policy's 0.173 noise is then ~0.09 rad)"""
    wrench_force_limit: float = 300.0
    """bound of each residual root force component [N] (ours)"""
    wrench_torque_limit: float = 100.0
    """bound of each residual root torque component [N m] (ours)"""
    wrench_horizontal_force_limit: float | None = None
    """bound of the two horizontal residual force components (x, y of the heading frame, Z up) [N];
    None: ``wrench_force_limit`` (ours; a smaller bound leaves the horizontal push to the feet)"""
    wrench_down_force_limit: float | None = None
    """bound of the downward (world -Z) residual root force [N]; None: ``wrench_force_limit``
    (ours; the upward bound stays ``wrench_force_limit``). The foot-slip and foot-skate fine-tunes
    learned to press the standing body onto the ground with this force, which buys its feet
    friction a real body's weight would not give (``benchmarks/residual_wrench_use.py``); a small
    bound leaves them the friction of their own weight"""
    termination_distance: float = 0.5
    """terminate when the mean joint position error exceeds this [m]"""
    hard_start_share: float = 0.0
    """share of episode starts drawn in proportion to the recent termination rate of their start
    segment (failure-weighted sampling of the motions the policy loses, in the spirit of PHC's hard
    motion mining; ours); the rest are uniform over the library's start frames. 0 (the default):
    every start uniform, the draws bit-identical to a config without the option. In [0, 1]"""
    hard_start_segment_frames: int = 30
    """length of the start segments whose termination rates weight the hard starts [frames at 30
    fps]: an episode's end counts for the segment of its start frame"""
    hard_start_half_life: float = 3200.0
    """half-life of the segments' termination and episode counts [env steps] (each step multiplies
    them by ``0.5 ** (1 / half_life)``; 3200 steps are 100 epochs of 32 steps)"""
    hard_start_exclude: tuple[str, ...] = ()
    """clips the hard starts never draw from (their uniform starts stay): names or shell-style
    patterns (``fnmatch``, e.g. ``"deepmimic_getup-*"``), each matching at least one clip of the
    library; for references no body can follow, which would otherwise take the hard starts"""
    init_clearance: float = 0.005
    """height left between the lowest contact point and the ground at a reset [m]"""
    seed: int = 0
    """seed of the episodes' (clip, start frame) draws"""
    env_id_offset: int = 0
    """global id of this env's first env (several devices: distinct, contiguous ranges)"""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """reward weights and scales"""
    sim: SimConfig = field(default_factory=SimConfig)
    """simulator options (substeps, contact, CUDA graph)"""
    cuda_graph_step: bool = True
    """on CUDA, replay all of step() as one CUDA graph (static outputs: the same tensors every call,
    overwritten by the next step; see graph_step.py and docs/graph_step.md); ignored on CPU"""
    observation_kernel: bool = False
    """compute the observation in one Warp launch (kernels/observation.py) instead of ~700 torch operators"""

    @staticmethod
    def from_dict(d: dict) -> "ImitationEnvConfig":
        """Rebuild a config from ``dataclasses.asdict`` output (unknown keys raise ``ValueError``)."""
        names = {f.name for f in dataclasses.fields(ImitationEnvConfig)}
        extra = set(d) - names
        if extra:
            raise ValueError(f"config: unknown ImitationEnvConfig fields {sorted(extra)}")
        kw = dict(d)
        if "reward" in kw:
            kw["reward"] = RewardConfig(**kw["reward"])
        if "sim" in kw:
            # a saved sim config without ``joint_limits`` ran without them: SimConfig.from_dict
            kw["sim"] = SimConfig.from_dict(dict(kw["sim"]))
        return ImitationEnvConfig(**kw)

    def __post_init__(self) -> None:
        if self.episode_frames < 1:
            raise ValueError(f"ImitationEnvConfig.episode_frames: expected >= 1, got {self.episode_frames}")
        if not isinstance(self.cuda_graph_step, bool):
            raise ValueError(f"ImitationEnvConfig.cuda_graph_step: expected a bool, got {self.cuda_graph_step!r}")
        if not isinstance(self.observation_kernel, bool):
            raise ValueError(f"ImitationEnvConfig.observation_kernel: expected a bool, got {self.observation_kernel!r}")
        if self.num_future_frames < 1:
            raise ValueError(f"ImitationEnvConfig.num_future_frames: expected >= 1, got {self.num_future_frames}")
        for name in ("action_scale", "termination_distance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ImitationEnvConfig.{name}: expected a positive number, got {getattr(self, name)!r}")
        for name in ("wrench_force_limit", "wrench_torque_limit", "init_clearance"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ImitationEnvConfig.{name}: expected a non-negative number, got {getattr(self, name)!r}")
        h = self.hard_start_share
        if not (isinstance(h, (int, float)) and not isinstance(h, bool) and 0.0 <= h <= 1.0):
            raise ValueError(f"ImitationEnvConfig.hard_start_share: expected a number in [0, 1], got {h!r}")
        n = self.hard_start_segment_frames
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            raise ValueError(f"ImitationEnvConfig.hard_start_segment_frames: expected a positive integer, got {n!r}")
        ex = self.hard_start_exclude
        if isinstance(ex, list):  # a config read back from JSON
            ex = tuple(ex)
            object.__setattr__(self, "hard_start_exclude", ex)
        if not (isinstance(ex, tuple) and all(isinstance(x, str) and x for x in ex)):
            raise ValueError(f"ImitationEnvConfig.hard_start_exclude: expected a tuple of clip names or patterns, got {ex!r}")
        if ex and not self.hard_start_share > 0:
            raise ValueError("ImitationEnvConfig.hard_start_exclude: leaves clips out of the hard starts; "
                             "it needs hard_start_share > 0")
        if not (isinstance(self.hard_start_half_life, (int, float)) and self.hard_start_half_life > 0):
            raise ValueError(f"ImitationEnvConfig.hard_start_half_life: expected a positive number of steps, "
                             f"got {self.hard_start_half_life!r}")
        for name in ("wrench_horizontal_force_limit", "wrench_down_force_limit"):
            h = getattr(self, name)
            if h is not None and not (isinstance(h, (int, float)) and not isinstance(h, bool) and h >= 0):
                raise ValueError(f"ImitationEnvConfig.{name}: expected None or a non-negative force [N], got {h!r}")

    def for_tracking(self) -> "ImitationEnvConfig":
        """These settings for tracking given clips from their first frame (evaluation, the
        physics projection): the training-only episode-start settings (``hard_start_share``,
        ``hard_start_exclude``) off, so a policy trained with hard starts on one library tracks any
        other; everything the policy sees and the simulation does is unchanged."""
        return dataclasses.replace(self, hard_start_share=0.0, hard_start_exclude=())


class ImitationEnv:
    """Vectorized motion imitation on the Warp humanoid (see the module docstring).

    Args:
        library: the reference clips (on ``device``; built with the body's rest offsets).
        num_envs: parallel envs B.
        config: settings.
        body: the simulated humanoid (default: SMPL mean shape).
        device: Warp / torch device ("cpu", "cuda:0").
    """

    def __init__(self, library: MotionLibrary, num_envs: int, config: ImitationEnvConfig = ImitationEnvConfig(),
                 body: BodySpec | None = None, device: str = "cpu") -> None:
        if not isinstance(library, MotionLibrary):
            raise ValueError(f"library: expected a MotionLibrary, got {type(library).__name__}")
        if abs(library.fps - 30.0) > 1e-6:
            raise ValueError(f"library: expected references at 30 fps (the policy rate), got {library.fps}")
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs!r}")
        self.config = config
        self.library = library
        self.body = body or default_body()
        self.model = Model.from_spec(self.body, num_envs=int(num_envs), device=device, config=config.sim)
        self.sim = Simulator(self.model)
        self.device = torch.device(wp.device_to_torch(self.model.device))
        if library.data.root_pos.device != self.device:
            raise ValueError(f"library: expected tensors on {self.device}, got {library.data.root_pos.device}")
        self.num_envs = int(num_envs)
        self.obs_dim = observation_dim(config.num_future_frames)
        self.act_dim = ACT_DIM
        self._states = [self.sim.make_state(), self.sim.make_state()]
        self._control = self.sim.make_control()
        self._ctrl = self._control.torch()
        B, dev = self.num_envs, self.device
        self.env_ids = torch.arange(B, device=dev, dtype=torch.int64) + int(config.env_id_offset)
        self.clip = torch.zeros(B, dtype=torch.int64, device=dev)
        self.frame = torch.zeros(B, dtype=torch.int64, device=dev)
        self.episode_step = torch.zeros(B, dtype=torch.int64, device=dev)
        self.episode_count = torch.zeros(B, dtype=torch.int64, device=dev)
        # contact points (body, point in the body frame, radius) for the reset lift (set up once)
        start = self.model.body_point_start.numpy().astype(np.int64)
        count = self.model.body_point_count.numpy().astype(np.int64)
        pidx = torch.as_tensor(np.concatenate([np.arange(a, a + c) for a, c in zip(start, count)]), device=dev)
        self._point_body = torch.repeat_interleave(torch.arange(len(count), device=dev), torch.as_tensor(count, device=dev))
        self._point_pos = wp.to_torch(self.model.point_pos)[pidx].clone()
        self._point_radius = wp.to_torch(self.model.point_radius)[pidx].clone()
        # the feet's contact points (ankle and toe bodies; the body order is depth-first)
        smpl_of_body = torch.as_tensor(skeleton.DFS_TO_SMPL, device=dev)[self._point_body]
        feet = torch.as_tensor(skeleton.LEFT_FOOT_JOINTS + skeleton.RIGHT_FOOT_JOINTS, device=dev)
        self._foot_points = torch.nonzero(torch.isin(smpl_of_body, feet)).flatten()
        # the foot bodies (sim order) and, per foot point, its slot among them (foot_skate)
        self._foot_bodies, self._foot_point_slot = torch.unique(self._point_body[self._foot_points], return_inverse=True)
        fh = config.wrench_force_limit if config.wrench_horizontal_force_limit is None else config.wrench_horizontal_force_limit
        wl = [fh, fh, config.wrench_force_limit] + [config.wrench_torque_limit] * 3
        self._wrench_limit = torch.tensor(wl, device=dev, dtype=torch.float32)
        # the bounds of the negative side: the same but for the downward force
        fd = config.wrench_force_limit if config.wrench_down_force_limit is None else config.wrench_down_force_limit
        self._wrench_limit_neg = torch.tensor(wl[:2] + [fd] + wl[3:], device=dev, dtype=torch.float32)
        # failure-weighted starts: per start segment, decayed counts of episode ends and terminations
        self._hard = config.hard_start_share > 0
        if self._hard:
            self._segments = library.start_segments(config.hard_start_segment_frames)
            S = self._segments.num_segments
            self.segment_ends = torch.zeros(S, dtype=torch.float64, device=dev)
            self.segment_terminations = torch.zeros(S, dtype=torch.float64, device=dev)
            self._count_decay = 0.5 ** (1.0 / float(config.hard_start_half_life))
            # 0 for the segments of the clips the hard starts leave out, 1 elsewhere
            keep = np.ones(len(library.names), dtype=np.float64)
            for pattern in config.hard_start_exclude:
                hit = [i for i, n in enumerate(library.names) if fnmatch.fnmatchcase(n, pattern)]
                if not hit:
                    raise ValueError(f"ImitationEnvConfig.hard_start_exclude: {pattern!r} matches no clip of the library")
                keep[hit] = 0.0
            self._hard_keep = torch.as_tensor(keep, device=dev)[self._segments.clip]
        # the graphed step (CUDA only; on CPU the option is ignored and step() runs eagerly)
        self._graphed = GraphedStep(self) if config.cuda_graph_step and dev.type == "cuda" else None

    # ------------------------------------------------------------------------------ helpers
    @property
    def state(self):
        """The current simulator :class:`State`."""
        return self._states[0]

    def _future(self, clip: torch.Tensor, frame: torch.Tensor) -> list[ReferenceFrames]:
        return [self.library.frames(clip, frame + k) for k in range(1, self.config.num_future_frames + 1)]

    def observation(self, state=None) -> torch.Tensor:
        """Observations ``[B, obs_dim]`` of ``state`` (default: the current one) against the
        references that follow each env's current frame."""
        t = (state or self.state).torch()
        observe = imitation_observation_warp if self.config.observation_kernel else imitation_observation
        return observe(t.body_pos, t.body_quat, t.body_lin_vel, t.body_ang_vel, self._future(self.clip, self.frame))

    def foot_slip(self, state=None) -> torch.Tensor:
        """Mean squared horizontal speed [m^2/s^2] ``[B]`` of the foot bodies' contact points that
        are in ground contact (below the ground by the simulator's rule: centre height minus radius
        under ``SimConfig.ground_height``) in ``state`` (default: the current one); 0 where no foot
        point is in contact. A point's velocity is its body's origin velocity plus
        ``omega x (R p)`` (world frame, Z up)."""
        t = (state or self.state).torch()
        B = self.num_envs
        pb = self._point_body[self._foot_points]
        arm = rot.quat_rotate(t.body_quat[:, pb], self._point_pos[self._foot_points].expand(B, -1, 3))
        height = t.body_pos[:, pb, 2] + arm[..., 2] - self._point_radius[self._foot_points]
        vel = t.body_lin_vel[:, pb] + torch.cross(t.body_ang_vel[:, pb], arm, dim=-1)
        down = (height < self.model.config.ground_height).to(vel.dtype)
        slip2 = (vel[..., :2] ** 2).sum(-1)
        return (slip2 * down).sum(-1) / down.sum(-1).clamp_min(1.0)

    def foot_skate(self, state=None) -> torch.Tensor:
        """Mean horizontal speed [m/s] ``[B]`` of the foot joints (the origins of the L_Ankle, L_Foot,
        R_Ankle and R_Foot bodies) whose body's lowest contact point (centre height minus radius) is
        at most ``config.reward.skate_contact_height`` above ``SimConfig.ground_height`` in ``state``
        (default: the current one); 0 where no foot body is that low. It is the per-frame quantity of
        the Skate metric (docs/metrics.md), as a speed instead of a displacement per frame pair
        (world frame, Z up)."""
        t = (state or self.state).torch()
        B = self.num_envs
        fp = self._foot_points
        pb = self._point_body[fp]
        arm = rot.quat_rotate(t.body_quat[:, pb], self._point_pos[fp].expand(B, -1, 3))
        height = t.body_pos[:, pb, 2] + arm[..., 2] - self._point_radius[fp]
        nb = self._foot_bodies.shape[0]
        low = torch.full((B, nb), float("inf"), device=height.device, dtype=height.dtype)
        low = low.scatter_reduce(1, self._foot_point_slot.expand(B, -1), height, reduce="amin")
        near = (low <= self.model.config.ground_height + self.config.reward.skate_contact_height).to(height.dtype)
        speed = t.body_lin_vel[:, self._foot_bodies, :2].norm(dim=-1)
        return (speed * near).sum(-1) / near.sum(-1).clamp_min(1.0)

    def lift(self, ref: ReferenceFrames) -> torch.Tensor:
        """Upward shift [m] ``[k]`` that leaves ``init_clearance`` under the lowest contact point of ``ref``."""
        pb = self._point_body
        pts = ref.body_pos[:, pb] + rot.quat_rotate(ref.body_quat[:, pb], self._point_pos.expand(ref.body_pos.shape[0], -1, 3))
        low = (pts[..., 2] - self._point_radius).amin(-1)
        return (self.model.config.ground_height + self.config.init_clearance - low).clamp_min(0.0)

    def _write_state(self, state, mask: torch.Tensor, q: torch.Tensor, qd: torch.Tensor) -> None:
        """Set envs ``mask`` of ``state`` to ``q``, ``qd`` on the device and refresh body poses."""
        t = state.torch()
        m = mask[:, None]
        t.q.copy_(torch.where(m, q, t.q))
        t.qd.copy_(torch.where(m, qd, t.qd))
        t.nonfinite.copy_(torch.where(mask, torch.zeros_like(t.nonfinite), t.nonfinite))
        # body poses and velocities from q, qd (the simulator's kinematics pass; no host sync)
        self.sim._kinematics(state)

    @property
    def start_segments(self):
        """The library's start segments the hard starts count in (:class:`StartSegments`;
        ``config.hard_start_share`` > 0 only): ``clip[s]``, ``first[s]`` map segment ``s`` of
        :attr:`segment_ends` / :attr:`segment_terminations` to its clip and first start frame."""
        if not self._hard:
            raise ValueError("start_segments: the env has no hard starts (ImitationEnvConfig.hard_start_share is 0)")
        return self._segments

    def segment_termination_rate(self) -> torch.Tensor:
        """Each start segment's recent termination rate ``[S]`` (float64): decayed terminations
        over decayed episode ends + 1 (0 for a segment no episode has ended from); the weights of
        the hard starts (``config.hard_start_share`` > 0 only)."""
        if not self._hard:
            raise ValueError("segment_termination_rate: the env has no hard starts (ImitationEnvConfig.hard_start_share is 0)")
        return self.segment_terminations / (self.segment_ends + 1.0)

    def _count_episode_ends(self, terminated: torch.Tensor, done: torch.Tensor) -> None:
        """Decay the segments' counts by one step and add the episodes that ended now (``done``
        ``[B]``), each to the segment of its start frame; in place (the graphed step replays it)."""
        seg = self._segments.of(self.clip, self.frame - self.episode_step)
        self.segment_ends.mul_(self._count_decay).index_add_(0, seg, done.to(torch.float64))
        self.segment_terminations.mul_(self._count_decay).index_add_(0, seg, terminated.to(torch.float64))

    def _reset_mask(self, mask: torch.Tensor) -> None:
        """Start new episodes in envs ``mask`` (drawn for every env, selected by the mask)."""
        ep = self.episode_count + mask.to(torch.int64)
        clip, frame = self.library.sample_starts(self.config.seed, self.env_ids, ep)
        if self._hard:
            # a share of the starts from the segments the policy loses (uniform ones while none has)
            rate = self.segment_termination_rate() * self._hard_keep
            seed = self.config.seed
            hard_clip, hard_frame = self._segments.sample(rate, hash_uniform(seed, self.env_ids, ep, stream=3),
                                                          hash_uniform(seed, self.env_ids, ep, stream=4))
            use = (hash_uniform(seed, self.env_ids, ep, stream=2) < self.config.hard_start_share) & (rate.sum() > 0)
            clip = torch.where(use, hard_clip, clip)
            frame = torch.where(use, hard_frame, frame)
        self.episode_count = ep
        self.reset_envs(mask, clip, frame, lift=True)

    # ------------------------------------------------------------------------------ the env
    def reset(self) -> torch.Tensor:
        """Start a new episode in every env; returns the observations ``[B, obs_dim]``."""
        self._reset_mask(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self.observation(self.state)

    def reset_to(self, clip: torch.Tensor, frame: torch.Tensor, lift: bool = True) -> torch.Tensor:
        """Put every env on (clip ``[B]``, frame ``[B]``) of the library; returns the observations."""
        everyone = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self.reset_envs(everyone, clip, frame, lift)
        return self.observation(self.state)

    def reset_envs(self, mask: torch.Tensor, clip: torch.Tensor, frame: torch.Tensor, lift: bool = True) -> None:
        """Put envs ``mask`` ``[B]`` on (clip ``[B]``, frame ``[B]``) (read where ``mask``), their
        episode step at 0; with ``lift``, raised clear of the ground (see :meth:`lift`)."""
        clip = clip.to(self.device, torch.int64)
        frame = frame.to(self.device, torch.int64)
        self.clip = torch.where(mask, clip, self.clip)
        self.frame = torch.where(mask, frame, self.frame)
        self.episode_step = torch.where(mask, torch.zeros_like(self.episode_step), self.episode_step)
        ref = self.library.frames(self.clip, self.frame)
        q = ref.sim_q()
        if lift:
            q[:, 2] += self.lift(ref)
        self._write_state(self.state, mask, q, ref.sim_qd())

    def apply_action(self, action: torch.Tensor) -> torch.Tensor:
        """Write PD targets and the root wrench of ``action`` ``[B, 75]`` into the control;
        returns the clipped normalised wrench ``[B, 6]``."""
        B = self.num_envs
        if tuple(action.shape) != (B, ACT_DIM):
            raise ValueError(f"action: expected shape [{B}, {ACT_DIM}], got {tuple(action.shape)}")
        action = action.to(self.device, torch.float32)
        ref_next = self.library.frames(self.clip, self.frame + 1)
        offs = rot.quat_from_rotvec(action[:, :NUM_JOINT_ACTIONS].reshape(B, 23, 3) * self.config.action_scale)
        self._ctrl.joint_target.copy_(rot.quat_mul(ref_next.local_quat[:, 1:], offs))
        w = action[:, NUM_JOINT_ACTIONS:].clamp(-1.0, 1.0)
        h = rot.quat_heading(self.state.torch().body_quat[:, 0])
        wrench = w * torch.where(w < 0, self._wrench_limit_neg, self._wrench_limit)
        self._ctrl.root_wrench.copy_(torch.cat([rot.quat_rotate(h, wrench[:, :3]), rot.quat_rotate(h, wrench[:, 3:])], -1))
        return w

    def step_no_reset(self, action: torch.Tensor):
        """One 30 Hz step of every env without resetting those that end.

        Returns ``(obs, reward, terminated, truncated, info)`` as :meth:`step`, with ``obs`` the
        observation each env reached (0 where non-finite) and no ``final_obs``. Always eager
        (``cuda_graph_step`` applies to :meth:`step` alone).
        """
        return self._step_no_reset(action, sim_graph=True)

    def _step_no_reset(self, action: torch.Tensor, sim_graph: bool, observe: bool = True):
        """:meth:`step_no_reset`; ``observe=False`` skips the observation (``obs`` is then None and
        ``nonfinite`` covers the simulation, reward and joint error only), for a caller that
        observes once itself after its own resets (the projection's tracking loop)."""
        w = self.apply_action(action)
        s_in, s_out = self._states
        self.sim.step(s_in, s_out, self._control, graph=sim_graph)
        self._states = [s_out, s_in]
        self.frame = self.frame + 1
        self.episode_step = self.episode_step + 1
        ref = self.library.frames(self.clip, self.frame)
        t = s_out.torch()
        B = self.num_envs
        local = rot.quat_normalize(t.q[:, 7:].reshape(B, 23, 4))
        slip = self.foot_slip(s_out)  # logged always; in the reward only with a foot-slip penalty
        skate = self.foot_skate(s_out)  # likewise, with a foot-skate penalty
        reward, terms = imitation_reward(local, ref.local_quat[:, 1:], t.qd[:, 6:].reshape(B, 23, 3), ref.joint_ang_vel,
                                         t.body_pos, ref.body_pos, t.body_quat, ref.body_quat, w, self.config.reward,
                                         foot_slip=slip, foot_skate=skate)
        joint_error = (t.body_pos - ref.body_pos).norm(dim=-1).mean(-1)
        bad = (t.nonfinite != 0) | ~torch.isfinite(reward) | ~torch.isfinite(joint_error)
        obs = None
        if observe:
            obs = self.observation(s_out)
            bad = bad | ~torch.isfinite(obs).all(-1)
            obs = torch.where(bad[:, None], torch.zeros_like(obs), obs)
        reward = torch.where(bad, torch.zeros_like(reward), reward)
        terminated = bad | (joint_error > self.config.termination_distance)
        at_end = self.frame >= self.library.clip_length[self.clip] - 1
        truncated = ~terminated & ((self.episode_step >= self.config.episode_frames) | at_end)
        zero = torch.zeros((), device=self.device)
        joint_error = torch.where(bad, zero, joint_error)
        info = {
            "nonfinite": bad,
            "joint_error": joint_error,
            "clip": self.clip,
            "frame": self.frame,
            "log": {
                "nonfinite": bad.to(torch.float32).sum(),
                "terminated": terminated.to(torch.float32).mean(),
                "joint_error_m": joint_error.mean(),
                "foot_slip_m2_s2": torch.where(bad, zero, slip).mean(),
                "foot_skate_m_s": torch.where(bad, zero, skate).mean(),
                **{k: torch.where(bad, zero, v).mean() for k, v in terms.items()},
            },
        }
        return obs, reward, terminated, truncated, info

    def step(self, action: torch.Tensor):
        """One 30 Hz step of every env; returns ``(obs, reward, terminated, truncated, info)``.

        Envs that ended are reset (new random episodes) and ``obs`` is their first observation.
        ``info``: ``final_obs`` ``[B, obs_dim]`` (before resets; 0 where non-finite),
        ``nonfinite`` ``[B]`` bool, ``joint_error`` ``[B]`` mean joint position error [m],
        ``clip``/``frame`` ``[B]`` the reference reached, and ``log`` (scalar means, with ``foot_slip_m2_s2`` the mean of :meth:`foot_slip`, ``foot_skate_m_s`` of :meth:`foot_skate`).

        The step makes no host synchronisation (no ``.item()``, no data-dependent shapes).
        With ``config.cuda_graph_step`` on a CUDA device it is one CUDA graph replay
        (:mod:`warp_physdiff.imitation.graph_step`): the returned tensors are then the same
        static tensors every call, overwritten by the next ``step``; clone what you keep.
        """
        if self._graphed is not None:
            return self._graphed.step(action)
        return self._step(action, sim_graph=True)

    def _step(self, action: torch.Tensor, sim_graph: bool):
        """:meth:`step`, eager; ``sim_graph`` False launches the simulator's kernels one by one
        (no nested CUDA graph), as inside the graphed step's capture."""
        obs, reward, terminated, truncated, info = self._step_no_reset(action, sim_graph)
        info["final_obs"] = obs
        done = terminated | truncated
        if self._hard:
            self._count_episode_ends(terminated, done)
            rate = self.segment_termination_rate()
            info["log"]["hard_segment_rate_max"] = rate.max().to(torch.float32)
            info["log"]["hard_segments_above_10pct"] = (rate > 0.1).to(torch.float32).mean()
        self._reset_mask(done)
        obs = torch.where(done[:, None], self.observation(self.state), obs)
        return obs, reward, terminated, truncated, info

    # -------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Episode counters, references in use and the simulation state (``q``, ``qd``)."""
        t = self.state.torch()
        s = {"clip": self.clip.clone(), "frame": self.frame.clone(), "episode_step": self.episode_step.clone(),
             "episode_count": self.episode_count.clone(), "q": t.q.clone(), "qd": t.qd.clone(),
             "nonfinite": t.nonfinite.clone()}
        if self._hard:
            s["segment_ends"] = self.segment_ends.clone()
            s["segment_terminations"] = self.segment_terminations.clone()
        return s

    def load_state_dict(self, s: dict) -> None:
        """Restore a :meth:`state_dict` (same number of envs)."""
        if tuple(s["clip"].shape) != (self.num_envs,):
            raise ValueError(f"state: expected {self.num_envs} envs, got {tuple(s['clip'].shape)}")
        for k in ("clip", "frame", "episode_step", "episode_count"):
            setattr(self, k, s[k].to(self.device, torch.int64).clone())
        all_envs = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self._write_state(self.state, all_envs, s["q"].to(self.device), s["qd"].to(self.device))
        self.state.torch().nonfinite.copy_(s["nonfinite"].to(self.device))
        if self._hard:
            # a state saved without hard starts restarts their counts from 0
            for k in ("segment_ends", "segment_terminations"):
                v = s.get(k)
                if v is not None and tuple(v.shape) != (self._segments.num_segments,):
                    raise ValueError(f"state[{k!r}]: expected {self._segments.num_segments} segments, got {tuple(v.shape)}")
                getattr(self, k).copy_(v.to(self.device, torch.float64) if v is not None else torch.zeros_like(getattr(self, k)))

    def config_dict(self) -> dict:
        """The env's settings as JSON-like data (saved with checkpoints)."""
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "config": dataclasses.asdict(self.config)}
