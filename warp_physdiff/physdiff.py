"""PhysDiff: physics-guided motion diffusion (Yuan et al., ICCV 2023), end to end.

:class:`PhysDiffSampler` runs the kinematic denoiser (:class:`~warp_physdiff.diffusion.MotionGenerator`)
and, at the steps of a :class:`ProjectionSchedule`, replaces the x0 prediction by its physics
projection, through the diffusion loop's ``x0_hook`` (the scheduler and the loop hold no physics):

1. raw x0 features (B, T, 263) at 20 fps -> world joints, Z up
   (:func:`~warp_physdiff.motion.humanml3d.features_to_joints`, the corpus's sole offset restored
   so that the feet meet the ground z = 0), one frame extrapolated at the end (the features of an
   L-frame clip have L rows and need L + 1 frames);
2. joints -> SMPL rotations on the simulated body's skeleton (:func:`~warp_physdiff.motion.ik.ik_from_joints`);
3. all samples of the batch projected together by :class:`~warp_physdiff.imitation.PhysicsProjector`
   (resampled 20 -> 30 fps for the policy and the simulator, and back);
4. the simulated motions -> HumanML3D features (:func:`~warp_physdiff.motion.humanml3d.motion_to_features`),
   which the generator normalises and hands back to the scheduler; sampling continues.

When the last projection is at the final step (``End K``, the paper's choice), the output is the
simulated motion itself. Otherwise (kinematic sampling, ``Uniform N``, ``Start M End N``) the
final features go through the same joints -> IK path without simulation, so kinematic and
simulated outputs are measured on the same skeleton and geometry. The post-processing baseline
(``post1``, ``post3``) samples kinematically and projects the final motion R times.

A projection where the humanoid failed (fell: mean joint error past the env's termination
distance) and was reset onto the reference is reported per sample (``SampleResult.success``,
``failed_frames``), never silently passed as plausible.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from .diffusion.guidance import DEFAULT_GUIDANCE_SCALE
from .diffusion.pipeline import MotionGenerator
from .diffusion.text_encoder import check_texts
from .imitation.projector import PhysicsProjector, ProjectorConfig
from .metrics.physics import PhysicsMetrics, PhysicsMetricsConfig, physics_metrics
from .motion import humanml3d
from .motion import rotations as rot
from .motion.ik import IKConfig, ik_from_joints
from .motion.motion import Motion, forward_kinematics
from .motion.ops import resample_batch

__all__ = ["DEFAULT_SOLE_OFFSET", "ProjectionSchedule", "PhysDiffConfig", "SampleResult", "PhysDiffSampler",
           "features_to_ik_motions", "motions_to_features", "check_output_path", "save_result", "metrics_table"]

DEFAULT_SOLE_OFFSET = 0.0426
"""Height of the lowest joint above the ground in standing frames of the corpus [m] (the
features' ``meta.json`` ``sole_offset`` of the first full corpus, 0.04261 m): added back when
features become world joints."""


# ----------------------------------------------------------------------------- schedules
_SCHEDULE_FORMS = ("'none' (kinematic), 'endK' or 'endKspaceS' (e.g. 'end4', 'end4space2'), 'uniformN', "
                   "'startMendN' (e.g. 'start2end2'), 'postR' (post-processing, e.g. 'post3'), or an "
                   "explicit list of step indices 'steps:46,47,48,49' (0 = the noisiest step)")


@dataclass(frozen=True)
class ProjectionSchedule:
    """At which sampling steps the physics projection runs.

    Step indices count the sampling steps in order, 0 = the first (noisiest), K - 1 = the last.
    """

    kind: str = "end"
    """'none', 'end', 'uniform', 'start_end', 'steps' or 'post'"""
    count: int = 4
    """projections: K of End K, N of Uniform N, N of Start M End N, R of post-processing"""
    space: int = 1
    """steps between the projections of End K Space s"""
    start: int = 0
    """M of Start M End N"""
    steps: tuple[int, ...] = ()
    """the explicit step indices (kind 'steps')"""

    def __post_init__(self) -> None:
        if self.kind not in ("none", "end", "uniform", "start_end", "steps", "post"):
            raise ValueError(f"ProjectionSchedule.kind: expected one of none, end, uniform, start_end, steps, post; "
                             f"got {self.kind!r}")
        for name in ("count", "start"):
            if getattr(self, name) < 0:
                raise ValueError(f"ProjectionSchedule.{name}: expected >= 0, got {getattr(self, name)}")
        if self.space < 1:
            raise ValueError(f"ProjectionSchedule.space: expected >= 1, got {self.space}")
        if self.kind in ("end", "uniform", "post") and self.count < 1:
            raise ValueError(f"ProjectionSchedule.count: expected >= 1 for {self.kind!r}, got {self.count}")
        if self.kind == "steps" and (not self.steps or any(s < 0 for s in self.steps)):
            raise ValueError(f"ProjectionSchedule.steps: expected a non-empty list of step indices >= 0, got {self.steps}")

    @staticmethod
    def parse(text: "str | Sequence[int] | ProjectionSchedule") -> "ProjectionSchedule":
        """A schedule from its name (see ``_SCHEDULE_FORMS``), a list of step indices, or itself."""
        if isinstance(text, ProjectionSchedule):
            return text
        if not isinstance(text, str):
            try:
                steps = tuple(int(s) for s in text)
            except (TypeError, ValueError):
                raise ValueError(f"schedule: expected {_SCHEDULE_FORMS}; got {text!r}") from None
            return ProjectionSchedule("steps", count=len(steps), steps=steps)
        s = text.strip().lower().replace(" ", "").replace("_", "")
        if s in ("none", "kinematic", "off"):
            return ProjectionSchedule("none", count=0)
        m = re.fullmatch(r"end(\d+)(?:space(\d+))?", s)
        if m:
            return ProjectionSchedule("end", count=int(m[1]), space=int(m[2] or 1))
        m = re.fullmatch(r"uniform(\d+)", s)
        if m:
            return ProjectionSchedule("uniform", count=int(m[1]))
        m = re.fullmatch(r"start(\d+)end(\d+)", s)
        if m:
            if int(m[1]) + int(m[2]) < 1:
                raise ValueError(f"schedule: {text!r} has no projection; use 'none' for kinematic sampling")
            return ProjectionSchedule("start_end", count=int(m[2]), start=int(m[1]))
        m = re.fullmatch(r"post(?:processing)?(\d+)?", s)
        if m:
            return ProjectionSchedule("post", count=int(m[1] or 1))
        m = re.fullmatch(r"(?:steps:)?(\d+(?:,\d+)*)", s)
        if m:
            steps = tuple(int(v) for v in m[1].split(","))
            return ProjectionSchedule("steps", count=len(steps), steps=steps)
        raise ValueError(f"schedule: expected {_SCHEDULE_FORMS}; got {text!r}")

    @property
    def name(self) -> str:
        """The schedule's short name (parses back to the same schedule)."""
        if self.kind == "none":
            return "none"
        if self.kind == "end":
            return f"end{self.count}" + (f"space{self.space}" if self.space != 1 else "")
        if self.kind == "uniform":
            return f"uniform{self.count}"
        if self.kind == "start_end":
            return f"start{self.start}end{self.count}"
        if self.kind == "post":
            return f"post{self.count}"
        return "steps:" + ",".join(str(s) for s in self.steps)

    @property
    def post_repeats(self) -> int:
        """Projections of the final sample (post-processing baseline), 0 for in-loop schedules."""
        return self.count if self.kind == "post" else 0

    def hook_steps(self, num_steps: int) -> list[int]:
        """Sorted step indices (0 = noisiest, ``num_steps - 1`` = final) where the x0 prediction is
        projected, for ``num_steps`` sampling steps.

        - End K Space s: ``K-1, K-1-s, ..., K-1-(K-1)s`` counted back from the final step;
        - Uniform N: ``num_steps - 1 - floor(j * num_steps / N)`` for j = 0..N-1 (the last at the
          final step, the others evenly spaced before it);
        - Start M End N: the first M steps and the last N;
        - explicit steps: as given; 'none' and post-processing: none.
        """
        if not isinstance(num_steps, (int, np.integer)) or num_steps < 1:
            raise ValueError(f"num_steps: expected a positive integer, got {num_steps!r}")
        K = int(num_steps)
        if self.kind in ("none", "post"):
            return []
        if self.kind == "end":
            out = [K - 1 - j * self.space for j in range(self.count)]
        elif self.kind == "uniform":
            out = [K - 1 - (j * K) // self.count for j in range(self.count)]
        elif self.kind == "start_end":
            out = list(range(self.start)) + [K - 1 - j for j in range(self.count)]
        else:
            out = list(self.steps)
        bad = [s for s in out if not 0 <= s < K]
        if bad or (self.kind == "uniform" and self.count > K) or (self.kind == "start_end" and self.start + self.count > K):
            raise ValueError(f"schedule: {self.name!r} needs steps {sorted(set(out))} but sampling has {K} steps "
                             f"(indices 0..{K - 1})")
        if len(set(out)) != len(out):
            raise ValueError(f"schedule: {self.name!r} names a step twice for {K} steps: {sorted(out)}")
        return sorted(out)


# ----------------------------------------------------------------------------- conversions
def features_to_ik_motions(features: Sequence[np.ndarray], fps: float, offsets: np.ndarray,
                           sole_offset: float = DEFAULT_SOLE_OFFSET, ik: IKConfig | None = None,
                           extend: int = 0, keep_rotations: bool = True) -> list[Motion]:
    """Motions (SMPL rotations by IK on ``offsets``) of raw HumanML3D feature sequences.

    Args:
        features: per sample, (L_i, 263) raw features (numpy or torch) at ``fps``.
        fps: their frame rate [Hz] (20).
        offsets: (24, 3) rest offsets of the skeleton to solve for [m] (the simulated body's).
        sole_offset: height added to the recovered joints so the feet meet z = 0 [m].
        ik: IK settings (default: analytic).
        extend: frames appended at the end (1 to cover the L + 1 frames that L feature rows
            describe): the first moves every joint by the last row's own joint velocities (the
            frame those velocities lead to), further ones continue at that velocity; they
            repeat the last frame's rotations.
        keep_rotations: the IK keeps the features' own 6D rotations where the joint positions
            leave the rotations free (twist about each bone, head, wrists, toes:
            ``ik_from_joints(prior_quat=...)``); False: :func:`ik_from_joints`' heuristics choose them.

    Returns:
        one Motion of ``L_i + extend`` frames at ``fps`` per sample (Z up, world frame).
    """
    feats = []
    for i, f in enumerate(features):
        f = f.detach().cpu().double().numpy() if isinstance(f, torch.Tensor) else np.asarray(f, dtype=np.float64)
        if f.ndim != 2 or f.shape[1] != humanml3d.FEATURE_DIM:
            raise ValueError(f"features[{i}]: expected shape (L, {humanml3d.FEATURE_DIM}), got {f.shape}")
        feats.append(f)
    if not all(np.isfinite(f).all() for f in feats):
        return _features_to_ik_motions_each(feats, fps, offsets, sole_offset, ik, extend, keep_rotations)  # its errors
    groups: dict[int, list[int]] = {}
    for i, f in enumerate(feats):
        groups.setdefault(len(f), []).append(i)
    res: dict[int, Motion] = {}
    for idx in _chunks(groups, lambda L: L + extend, _CHUNK_FRAMES_IK):
        # samples of one length together: the same arithmetic as sample by sample
        j, r = _features_to_joints_batch(np.stack([feats[i] for i in idx]), sole_offset, extend, keep_rotations)
        root, q = ik_from_joints(j, offsets, ik, prior_quat=r)
        for k, i in enumerate(idx):
            res[i] = Motion(fps, root[k], q[k], offsets)
    return [res[i] for i in range(len(feats))]


_CHUNK_FRAMES = 1024
"""frames (samples x length) converted together: numpy arrays that stay in the CPU's caches (one
array of a whole large batch costs more in memory traffic than the Python loop it saves)"""
_CHUNK_FRAMES_IK = 2048
"""frames converted together from features to IK motions (the IK's torch work prefers larger)"""


def _chunks(groups: dict[int, list[int]], frames_of, chunk_frames: int) -> list[list[int]]:
    """The index lists of ``groups`` (length -> sample indices) cut into pieces of about
    ``chunk_frames`` frames (``frames_of(length)`` frames per sample)."""
    out = []
    for key, idx in groups.items():
        n = max(1, chunk_frames // max(1, frames_of(key)))
        out += [idx[a:a + n] for a in range(0, len(idx), n)]
    return out


def _features_to_joints_batch(f: np.ndarray, sole_offset: float, extend: int, keep_rotations: bool):
    """World joints (n, L + extend, 22, 3) [m] and, with ``keep_rotations``, the features' own
    local rotations (n, L + extend, 22, 4) (else None) of raw features (n, L, 263) float64, finite:
    :func:`features_to_ik_motions`' per-sample work on a batch of one length."""
    j = humanml3d.features_to_joints(f, sole_offset)
    r = _feature_rotations_batch(f) if keep_rotations else None
    if extend > 0:
        v = _last_row_joint_step_batch(f)
        j = np.concatenate([j, j[:, -1:] + v[:, None] * np.arange(1, extend + 1)[None, :, None, None]], 1)
        if r is not None:
            r = np.concatenate([r, np.repeat(r[:, -1:], extend, 1)], 1)
    return j, r


def _feature_rotations_batch(f: np.ndarray) -> np.ndarray:
    """:func:`~warp_physdiff.motion.humanml3d.feature_rotations` of finite raw features (n, T, 263):
    (n, T, 22, 4) w-x-y-z, sign-continuous in time."""
    n, T = f.shape[:2]
    J = humanml3d.NUM_JOINTS
    quat = rot.quat_identity((n, T, J))
    R_yup = rot.sixd_to_matrix(f[:, :, humanml3d.FEATURE_SLICES["rot6d"]].reshape(n, T, J - 1, 6))
    P = humanml3d._P
    quat[:, :, 1:] = rot.matrix_to_quat(P.T @ R_yup @ P)
    return rot.quat_continuous(quat, axis=1)


def _last_row_joint_step_batch(f: np.ndarray) -> np.ndarray:
    """:func:`_last_row_joint_step` of raw features (n, L, 263): (n, 22, 3) [m]."""
    r_rot, _ = humanml3d.recover_root_rot_pos(f)
    J = humanml3d.NUM_JOINTS
    vel = f[:, -1, humanml3d.FEATURE_SLICES["local_vel"]].reshape(-1, J, 3)
    v = rot.quat_rotate(np.broadcast_to(rot.quat_conj(r_rot[:, -1])[:, None], vel.shape[:-1] + (4,)), vel)  # Y up
    return np.stack([v[..., 2], v[..., 0], v[..., 1]], -1)


def _features_to_ik_motions_each(features, fps, offsets, sole_offset, ik, extend, keep_rotations) -> list[Motion]:
    """:func:`features_to_ik_motions` sample by sample (the reference of the batched path)."""
    groups: dict[int, list[int]] = {}
    joints_all, rots_all = [], []
    for i, f in enumerate(features):
        f = f.detach().cpu().double().numpy() if isinstance(f, torch.Tensor) else np.asarray(f, dtype=np.float64)
        if f.ndim != 2 or f.shape[1] != humanml3d.FEATURE_DIM:
            raise ValueError(f"features[{i}]: expected shape (L, {humanml3d.FEATURE_DIM}), got {f.shape}")
        j = humanml3d.features_to_joints(f, sole_offset)
        r = humanml3d.feature_rotations(f) if keep_rotations else None
        if extend > 0:
            v = _last_row_joint_step(f)
            j = np.concatenate([j, j[-1] + v * np.arange(1, extend + 1)[:, None, None]], 0)
            if r is not None:
                r = np.concatenate([r, np.repeat(r[-1:], extend, 0)], 0)
        joints_all.append(j)
        rots_all.append(r)
        groups.setdefault(len(j), []).append(i)
    res: dict[int, Motion] = {}
    for T, idx in groups.items():
        prior = np.stack([rots_all[i] for i in idx]) if keep_rotations else None
        root, q = ik_from_joints(np.stack([joints_all[i] for i in idx]), offsets, ik, prior_quat=prior)
        for k, i in enumerate(idx):
            res[i] = Motion(fps, root[k], q[k], offsets)
    return [res[i] for i in range(len(joints_all))]


def _last_row_joint_step(features: np.ndarray) -> np.ndarray:
    """World (Z up) displacement (22, 3) [m] of every joint from the last frame of raw features
    (L, 263) to the frame after it: the last row's joint velocities (heading frame of that row)
    turned into the world, as :func:`~warp_physdiff.motion.humanml3d.joints_to_features` made them."""
    r_rot, _ = humanml3d.recover_root_rot_pos(features)
    vel = features[-1, humanml3d.FEATURE_SLICES["local_vel"]].reshape(humanml3d.NUM_JOINTS, 3)
    v = rot.quat_rotate(np.broadcast_to(rot.quat_conj(r_rot[-1]), (humanml3d.NUM_JOINTS, 4)), vel)  # Y up
    return np.stack([v[:, 2], v[:, 0], v[:, 1]], -1)


def motions_to_features(motions: Sequence[Motion], num_rows: Sequence[int]) -> list[np.ndarray]:
    """HumanML3D features of motions at the features' rate, ``num_rows[i]`` rows each (a motion
    short of ``num_rows[i] + 1`` frames is padded with its last frame)."""
    motions, num_rows = list(motions), list(num_rows)
    cfg = humanml3d.FeatureConfig()
    at_rate = resample_batch(motions, cfg.fps)
    groups: dict[int, list[int]] = {}
    for i, m in enumerate(at_rate):
        if m.num_frames < 2:
            raise ValueError(f"motion: expected at least 2 frames at {cfg.fps} fps, got {m.num_frames}")
        groups.setdefault(m.num_frames, []).append(i)
    raw: list[np.ndarray | None] = [None] * len(motions)
    for idx in _chunks(groups, lambda T: T, _CHUNK_FRAMES):
        # the motions of one length together: the same arithmetic as humanml3d.motion_to_features
        quat = np.stack([at_rate[i].joint_quat for i in idx])
        joints, _ = forward_kinematics(np.stack([at_rate[i].root_pos for i in idx]), quat,
                                       np.stack([at_rate[i].offsets for i in idx])[:, None])
        for k, f in zip(idx, humanml3d.joints_to_features_batch(joints, quat, cfg)):
            raw[k] = f
    out = []
    for f, n in zip(raw, num_rows):
        if len(f) < n:
            f = np.concatenate([f, np.repeat(f[-1:], n - len(f), 0)], 0)
        out.append(f[:n].astype(np.float32))
    return out


# ----------------------------------------------------------------------------- sampler
@dataclass(frozen=True)
class PhysDiffConfig:
    """Settings of :class:`PhysDiffSampler`."""

    schedule: str = "end4"
    """projection schedule (:meth:`ProjectionSchedule.parse`): 'end4' = End 4 Space 1 (the paper's)"""
    num_inference_steps: int = 50
    """sampling steps"""
    guidance_scale: float = DEFAULT_GUIDANCE_SCALE
    """classifier-free guidance scale (2.5 = PhysDiff/MDM)"""
    method: str = ""
    """reverse step 'ddpm' or 'ddim' ('' = the denoiser's schedule)"""
    sole_offset: float = DEFAULT_SOLE_OFFSET
    """height added to recovered joints so the feet meet the ground [m]"""
    ik: IKConfig = field(default_factory=IKConfig)
    """inverse kinematics from joints to SMPL rotations"""
    keep_rotations: bool = True
    """IK keeps the x0's own 6D rotations where joint positions leave them free (bone twist, leaf
    bodies); False: the IK's heuristics choose them (the projection then drifts, docs/physdiff.md)"""
    projector: ProjectorConfig = field(default_factory=ProjectorConfig)
    """batch size and action mode of the projection"""
    metrics: PhysicsMetricsConfig = field(default_factory=PhysicsMetricsConfig)
    """rules of the physics metrics of the outputs"""
    progress: bool = True
    """tqdm progress bars"""

    def __post_init__(self) -> None:
        ProjectionSchedule.parse(self.schedule)
        if not isinstance(self.num_inference_steps, int) or self.num_inference_steps < 1:
            raise ValueError(f"PhysDiffConfig.num_inference_steps: expected a positive integer, got {self.num_inference_steps!r}")
        if self.method not in ("", "ddpm", "ddim"):
            raise ValueError(f"PhysDiffConfig.method: expected '', 'ddpm' or 'ddim', got {self.method!r}")
        if not np.isfinite(self.sole_offset):
            raise ValueError(f"PhysDiffConfig.sole_offset: expected a finite number of metres, got {self.sole_offset!r}")


@dataclass
class SampleResult:
    """What :meth:`PhysDiffSampler.sample` returns (N samples)."""

    motions: list[Motion]
    """the N output motions at the features' rate (20 fps), world frame, Z up, on the simulated
    body's skeleton: simulated when the last projection is at the final step or post-processing,
    else the final features through IK"""
    features: list[np.ndarray]
    """(L_i, 263) raw HumanML3D features of the final samples (of the simulated motion when the
    output is simulated)"""
    metrics: PhysicsMetrics
    """physics metrics of ``motions`` [mm]"""
    schedule: ProjectionSchedule
    """the schedule used"""
    hook_steps: list[int]
    """step indices where the x0 prediction was projected"""
    simulated: bool
    """whether ``motions`` are the simulated ones"""
    success: np.ndarray | None = None
    """(N,) bool: the humanoid never failed in any projection (None without physics)"""
    final_success: np.ndarray | None = None
    """(N,) bool: no failure in the projection that gave the output (None when not simulated)"""
    failed_frames: list[list[int]] = field(default_factory=list)
    """per sample, frames (20 fps) of the last projection where the humanoid failed and was reset"""
    projections: int = 0
    """projections run (in the loop and after it)"""
    timings: dict[str, float] = field(default_factory=dict)
    """seconds: 'total', 'projection' (IK + simulation + features)"""
    prompts: list[str] = field(default_factory=list)
    """the text or action of each sample"""


class PhysDiffSampler:
    """Physics-guided diffusion sampling (see the module docstring).

    Args:
        generator: the kinematic :class:`MotionGenerator` (its device is used for sampling).
        projector: the :class:`PhysicsProjector` (default: the shipped policy on ``device``).
        config: schedule, steps, guidance, IK and metric settings.
    """

    def __init__(self, generator: MotionGenerator, projector: PhysicsProjector | None = None,
                 config: PhysDiffConfig = PhysDiffConfig()) -> None:
        if not isinstance(generator, MotionGenerator):
            raise ValueError(f"generator: expected a MotionGenerator, got {type(generator).__name__}")
        self.generator = generator
        self.config = config
        self._projector = projector

    @classmethod
    def from_pretrained(cls, weights: str | Path | None = None, policy: str | Path | None = None,
                        device: str = "cpu", config: PhysDiffConfig = PhysDiffConfig()) -> "PhysDiffSampler":
        """Load the denoiser (None = the shipped weights) and the policy (None = the shipped one)."""
        gen = MotionGenerator.from_checkpoint(weights, device=device)
        return cls(gen, None if policy is None else PhysicsProjector(policy, device=_sim_device(device), config=config.projector),
                   config)

    @property
    def projector(self) -> PhysicsProjector:
        """The projector (the shipped policy, made on first use)."""
        if self._projector is None:
            self._projector = PhysicsProjector(device=_sim_device(str(self.generator.device)), config=self.config.projector)
        return self._projector

    @property
    def fps(self) -> float:
        return self.generator.fps

    @property
    def max_seconds(self) -> float:
        """Longest motion the denoiser makes [s]."""
        return self.generator.max_frames / self.generator.fps

    # -------------------------------------------------------------- checks
    def check_request(self, texts: Sequence[str] | None, actions: Sequence[str] | None,
                      seconds: float | Sequence[float]) -> tuple[list[str] | None, list[str] | None, list[int]]:
        """Validate prompts and lengths before any work; returns (texts, actions, frame counts).

        ``seconds`` is one length for all prompts or one per prompt; each must be > 0 and at most
        :attr:`max_seconds`.
        """
        if texts is None and actions is None:
            raise ValueError("texts/actions: give text prompts or action names")
        if texts is not None and actions is not None:
            raise ValueError("texts/actions: give text prompts or action names, not both")
        bundle = self.generator.bundle
        cfg = self.generator.model.config
        if texts is not None:
            texts = check_texts(texts)
            if not cfg.text_dim:
                raise ValueError("texts: this denoiser was trained without text conditioning; give actions")
            n = len(texts)
        else:
            if isinstance(actions, str):
                raise ValueError("actions: expected a list of action names, got a single string")
            actions = list(actions)
            if not actions:
                raise ValueError("actions: expected at least one action name")
            if not cfg.num_actions:
                raise ValueError("actions: this denoiser was trained without action labels; give texts")
            bad = [a for a in actions if a not in bundle.actions]
            if bad:
                raise ValueError(f"actions: unknown action name(s) {bad}; known: {', '.join(bundle.actions)}")
            n = len(actions)
        secs = [seconds] * n if isinstance(seconds, (int, float, np.floating, np.integer)) else list(seconds)
        if len(secs) != n:
            raise ValueError(f"seconds: expected one length or {n} (one per prompt), got {len(secs)}")
        frames = []
        for i, s in enumerate(secs):
            if not (isinstance(s, (int, float, np.floating, np.integer)) and np.isfinite(s) and s > 0):
                raise ValueError(f"seconds[{i}]: expected a length > 0 seconds, got {s!r}")
            if s > self.max_seconds + 1e-9:
                raise ValueError(f"seconds[{i}]: expected at most {self.max_seconds:g} s (the model's "
                                 f"{self.generator.max_frames} frames at {self.fps:g} fps), got {s:g}")
            f = int(round(s * self.fps))
            if f < 2:
                raise ValueError(f"seconds[{i}]: expected at least {2 / self.fps:g} s (2 frames at {self.fps:g} fps), got {s:g}")
            frames.append(min(f, self.generator.max_frames))
        return texts, actions, frames

    # -------------------------------------------------------------- projection
    def project_features(self, features: Sequence[np.ndarray]) -> tuple[list[Motion], list[np.ndarray], np.ndarray, list[list[int]]]:
        """One physics projection of raw feature sequences (all in one simulated batch).

        Returns:
            ``(motions, features, success, failed_frames)``: the simulated motions (L_i frames,
            20 fps), their raw features (L_i, 263), (N,) no-failure flags, failure frames.
        """
        rows = [len(f) for f in features]
        kin = features_to_ik_motions(features, self.fps, self.projector.body.offsets, self.config.sole_offset,
                                     self.config.ik, extend=1, keep_rotations=self.config.keep_rotations)
        return self._project_motions(kin, rows)

    def project_x0(self, x0: torch.Tensor, frames: Sequence[int]):
        """The projection hook's work at one scheduled step: the raw x0 prediction (B, T, 263)
        whose sample ``b`` has ``frames[b]`` valid rows, projected (:meth:`project_features`).

        Returns:
            ``(x0_new, motions, features, success, failed_frames)``: ``x0`` with each sample's
            valid rows replaced by its projection's features (the padding rows kept), then as
            :meth:`project_features`.
        """
        n, T = len(frames), x0.shape[1]
        host = x0.detach().cpu().double().numpy()  # one device-to-host copy for the batch
        feats = [host[b, :frames[b]] for b in range(n)]
        motions, new, ok, failed = self.project_features(feats)
        # the new rows in one host-to-device copy; the padding rows stay x0's
        buf = np.zeros((n, T, x0.shape[2]), dtype=new[0].dtype if n else np.float32)
        for b in range(n):
            buf[b, :frames[b]] = new[b]
        valid = torch.arange(T, device=x0.device)[None, :] < torch.as_tensor(list(frames), device=x0.device)[:, None]
        out = torch.where(valid[..., None], torch.as_tensor(buf).to(device=x0.device, dtype=x0.dtype), x0)
        return out, motions, new, ok, failed

    def _project_motions(self, kin: list[Motion], rows: list[int]):
        res = self.projector.project_with_info(kin)
        feats = motions_to_features(res.motions, rows)
        motions = [m.slice(0, n) for m, n in zip(res.motions, rows)]
        failed = [[f for f in ff if f < n] for ff, n in zip(res.failed_frames, rows)]
        return motions, feats, np.asarray(res.success, dtype=bool), failed

    # -------------------------------------------------------------- sampling
    def sample(self, texts: Sequence[str] | None = None, actions: Sequence[str] | None = None,
               seconds: float | Sequence[float] = 4.0, seed: int = 0,
               schedule: str | ProjectionSchedule | Sequence[int] | None = None) -> SampleResult:
        """Sample one motion per prompt.

        Args:
            texts: text prompts (or None).
            actions: action names (or None); give texts or actions.
            seconds: length of every motion, or one per prompt [s].
            seed: seed of the diffusion noise.
            schedule: overrides ``config.schedule`` (a name, step list or :class:`ProjectionSchedule`).

        Returns:
            :class:`SampleResult`.
        """
        t_all = time.perf_counter()
        texts, actions, frames = self.check_request(texts, actions, seconds)
        sched = ProjectionSchedule.parse(self.config.schedule if schedule is None else schedule)
        K = self.config.num_inference_steps
        steps = sched.hook_steps(K)
        physics = sched.kind != "none"
        projector = self.projector if physics else None  # loaded before sampling starts
        n = len(frames)
        state = {"count": 0, "time": 0.0, "success": np.ones(n, dtype=bool), "last": None}

        def hook(x0: torch.Tensor, i: int, t: int) -> torch.Tensor:
            t0 = time.perf_counter()
            out, motions, new, ok, failed = self.project_x0(x0, frames)
            state["count"] += 1
            state["success"] &= ok
            state["last"] = (i, motions, new, ok, failed)
            state["time"] += time.perf_counter() - t0
            return out

        feats = self.generator.generate(
            frames, texts=texts, actions=actions, guidance_scale=self.config.guidance_scale,
            num_inference_steps=K, method=self.config.method or None,
            x0_hook=hook if steps else None, hook_steps=steps or None, seed=seed, progress=self.config.progress)
        simulated = False
        final_ok, failed = None, []
        last = state["last"]
        if last is not None and last[0] == K - 1:
            # the final step was projected: its output is the simulated motion
            _, motions, feats, final_ok, failed = last
            simulated = True
        elif sched.post_repeats:
            t0 = time.perf_counter()
            kin = features_to_ik_motions(feats, self.fps, projector.body.offsets, self.config.sole_offset,
                                         self.config.ik, extend=1, keep_rotations=self.config.keep_rotations)
            for _ in range(sched.post_repeats):
                res = projector.project_with_info(kin)
                kin = res.motions
                final_ok = np.asarray(res.success, dtype=bool)
                state["success"] &= final_ok
                failed = res.failed_frames
                state["count"] += 1
            feats = motions_to_features(kin, frames)
            motions = [m.slice(0, f) for m, f in zip(kin, frames)]
            failed = [[x for x in ff if x < f] for ff, f in zip(failed, frames)]
            state["time"] += time.perf_counter() - t0
            simulated = True
        else:
            offsets = (projector or self.projector).body.offsets if physics else _body_offsets(self._projector)
            motions = features_to_ik_motions(feats, self.fps, offsets, self.config.sole_offset, self.config.ik,
                                             keep_rotations=self.config.keep_rotations)
        prompts = list(texts if texts is not None else actions)
        for b, m in enumerate(motions):
            m.name = f"sample_{b:02d}"
            m.meta = {"prompt": prompts[b], "schedule": sched.name, "simulated": simulated,
                      "physics_success": None if final_ok is None else bool(final_ok[b])}
        body = self._projector.body if self._projector is not None else None
        metrics = physics_metrics(motions, body=body, config=self.config.metrics)
        return SampleResult(
            motions=motions, features=[np.asarray(f, dtype=np.float32) for f in feats], metrics=metrics,
            schedule=sched, hook_steps=steps, simulated=simulated,
            success=state["success"].copy() if physics else None, final_success=final_ok,
            failed_frames=failed, projections=state["count"],
            timings={"total": time.perf_counter() - t_all, "projection": state["time"]}, prompts=prompts)


def _sim_device(device: str) -> str:
    """The simulator's device name for a torch device ('cuda' -> 'cuda:0')."""
    d = str(device)
    return "cuda:0" if d == "cuda" else d


def _body_offsets(projector: PhysicsProjector | None) -> np.ndarray:
    from .body.spec import default_body

    return (projector.body if projector is not None else default_body()).offsets


# ----------------------------------------------------------------------------- outputs
OUTPUT_SUFFIXES = {"usd": (".usda", ".usdc", ".usd"), "npz": (".npz",), "gif": (".gif",)}


def check_output_path(path: str | Path, kind: str, name: str) -> Path:
    """``path`` as a Path after checking that it can be written as a ``kind`` file ('usd', 'npz',
    'gif'); ``name`` (e.g. '--out') is named in the ``ValueError``. Nothing is left behind
    (:func:`warp_physdiff.fileio.check_writable_file`)."""
    from .fileio import check_writable_file

    return check_writable_file(path, OUTPUT_SUFFIXES[kind], name)


def save_result(result: SampleResult, usd: str | Path | None = None, npz: str | Path | None = None,
                gif: str | Path | None = None, body=None) -> dict[str, list[Path]]:
    """Write a :class:`SampleResult`: all samples into one USD stage (side by side along +Y), the
    ``Motion`` batch ``.npz`` (:func:`~warp_physdiff.motion.motion.save_motions`, with per-sample
    ``penetrate``, ``float``, ``skate``, ``phys_err`` [mm] and ``physics_success``), and one GIF
    per sample (``FILE.gif`` for one sample, ``FILE_NN.gif`` for several). Returns the paths."""
    from .motion.motion import save_motions

    written: dict[str, list[Path]] = {}
    if usd is not None:
        from .export.usd import UsdExportOptions, export_usd

        written["usd"] = [export_usd(result.motions, usd, UsdExportOptions(body=body))]
    if npz is not None:
        ms = result.motions
        T = max(m.num_frames for m in ms)
        padded = [m if m.num_frames == T else Motion(m.fps, np.concatenate([m.root_pos, np.repeat(m.root_pos[-1:], T - m.num_frames, 0)]),
                                                     np.concatenate([m.joint_quat, np.repeat(m.joint_quat[-1:], T - m.num_frames, 0)]),
                                                     m.offsets, m.name, dict(m.meta, num_frames=m.num_frames)) for m in ms]
        ok = result.final_success if result.final_success is not None else np.zeros(len(ms), dtype=bool)
        extra = {"penetrate": result.metrics.penetrate, "float": result.metrics.floating, "skate": result.metrics.skate,
                 "phys_err": result.metrics.phys_err, "physics_success": np.asarray(ok, dtype=bool),
                 "simulated": np.full(len(ms), result.simulated), "num_frames": np.array([m.num_frames for m in ms])}
        written["npz"] = [save_motions(padded, npz, extra)]
    if gif is not None:
        from .export.render import RenderConfig, render_gif

        gif = Path(gif)
        paths = [gif] if len(result.motions) == 1 else [gif.with_name(f"{gif.stem}_{i:02d}.gif") for i in range(len(result.motions))]
        written["gif"] = [render_gif(m, p, RenderConfig(title=f"{m.name}: {m.meta.get('prompt', '')}"), body=body)
                          for m, p in zip(result.motions, paths)]
    return written


def metrics_table(result: SampleResult) -> str:
    """A markdown table of each sample's physics metrics [mm] and projection outcome."""
    lines = ["| sample | prompt | Penetrate | Float | Skate | Phys-Err | projection |",
             "|---|---|---:|---:|---:|---:|---|"]
    pm = result.metrics
    for i, m in enumerate(result.motions):
        if result.success is None:
            proj = "none (kinematic)"
        else:
            ok_final = result.final_success is None or bool(result.final_success[i])
            if bool(result.success[i]):
                proj = f"ok ({result.projections} projections)"
            elif ok_final:
                proj = f"fell in an earlier projection, final ok ({result.projections} projections)"
            else:
                fr = result.failed_frames[i] if i < len(result.failed_frames) else []
                proj = f"FAILED: fell, reset at frames {fr[:6]}{'...' if len(fr) > 6 else ''}"
        lines.append(f"| {i} | {result.prompts[i]} | {pm.penetrate[i]:.1f} | {pm.floating[i]:.1f} | {pm.skate[i]:.1f} | "
                     f"{pm.phys_err[i]:.1f} | {proj} |")
    return "\n".join(lines)
