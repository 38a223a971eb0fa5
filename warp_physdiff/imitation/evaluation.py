"""Imitation evaluation: how well a policy tracks whole reference clips (``docs/imitation.md``).

:func:`imitate` runs every motion of a batch in its own env, all at once, from its first frame
to its last (30 fps): the humanoid starts on the first frame (lifted clear of the ground, with
finite-difference velocities) and the policy acts with its mean action. When it fails (the env's
termination test: mean joint position error over ``termination_distance``, or a non-finite
simulation) it is put back onto the reference at that frame and goes on, and the clip counts as
a failure. :func:`tracking_metrics` scores the simulated joints against the reference ones;
:func:`evaluate_imitation` does both for a corpus split and adds the physics metrics.

Metrics (per clip, then the mean over clips, each clip weighing the same):

* ``success``: no failure over the whole clip;
* ``mpjpe_g``: global MPJPE, mean over frames 1..T-1 and the 24 joints of the world distance
  between simulated and reference joint positions [mm];
* ``mpjpe_l``: root-relative MPJPE, the same with each frame's pelvis position subtracted from
  both, over the 23 non-pelvis joints [mm];
* ``vel_err``: mean over frame pairs (t-1, t), t = 1..T-1, and the 24 joints of the norm of the
  difference of the joint displacements [mm / frame];
* ``acc_err``: mean over t = 1..T-2 and the 24 joints of the norm of the difference of the
  second differences ``p(t+1) - 2 p(t) + p(t-1)`` [mm / frame^2];
* ``residual_force`` / ``residual_torque``: mean over the T-1 policy steps of the norm of the
  applied residual root force [N] / torque [N m] (0 without the residual).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..body import skeleton
from ..body.spec import BodySpec, default_body
from ..metrics.physics import PhysicsMetrics, physics_metrics
from ..motion.motion import Motion
from ..policy import ActorCritic
from .env import ACT_DIM, ImitationEnvConfig
from .export import SHIPPED_POLICY
from .tracking import SIM_FPS, track_clips

__all__ = [
    "SIM_FPS",
    "MIN_FRAMES",
    "ImitationEvalConfig",
    "ImitationResult",
    "TrackingMetrics",
    "check_reference",
    "load_policy",
    "load_motion_file",
    "imitate",
    "tracking_metrics",
    "save_imitation",
    "evaluate_imitation",
    "format_tables",
]

MIN_FRAMES = 3
"""Fewest reference frames a clip needs (a step, and one acceleration sample)."""
MAX_OFFSET_DIFF = 0.02
"""Largest allowed difference between a motion's rest offsets and the body's [m]."""


@dataclass(frozen=True)
class ImitationEvalConfig:
    """Settings of :func:`imitate` and :func:`evaluate_imitation`."""

    residual: bool = True
    """apply the policy's residual root wrench (False: its 6 components are zeroed)"""
    deterministic: bool = True
    """act with the policy's mean (True) or sample from it"""
    seed: int = 0
    """seed of the action noise when not deterministic"""
    batch_size: int = 4096
    """clips simulated in parallel (one env each); more are done in batches"""


@dataclass
class ImitationResult:
    """What :func:`imitate` returns for M reference clips (each at 30 fps)."""

    simulated: list[Motion]
    """the simulated motions (SMPL order, the body's rest offsets), same lengths as the references"""
    reference: list[Motion]
    """the references as tracked: their rotations on the body's rest offsets"""
    success: np.ndarray
    """(M,) bool: no failure over the whole clip"""
    failed_frames: list[np.ndarray]
    """per clip, the frames where the humanoid failed and was put back onto the reference"""
    residual_wrench: list[np.ndarray]
    """per clip, (T, 6) the applied residual root force [N] and torque [N m] of the step that
    reached each frame (world frame; row 0 is zero)"""


@dataclass
class TrackingMetrics:
    """Per-clip tracking errors (see the module docstring for the definitions)."""

    success: np.ndarray
    """(M,) bool"""
    mpjpe_g: np.ndarray
    """(M,) global MPJPE [mm]"""
    mpjpe_l: np.ndarray
    """(M,) root-relative MPJPE [mm]"""
    vel_err: np.ndarray
    """(M,) velocity error [mm / frame]"""
    acc_err: np.ndarray
    """(M,) acceleration error [mm / frame^2]"""
    residual_force: np.ndarray
    """(M,) mean residual root force norm [N]"""
    residual_torque: np.ndarray
    """(M,) mean residual root torque norm [N m]"""
    num_frames: np.ndarray
    """(M,) frames per clip"""

    def mean(self, mask: np.ndarray | None = None) -> dict[str, float]:
        """Means over the clips of ``mask`` (default all); success as a percentage."""
        m = np.ones(len(self.success), bool) if mask is None else np.asarray(mask, bool)
        if not m.any():
            return {}
        keys = ("mpjpe_g", "mpjpe_l", "vel_err", "acc_err", "residual_force", "residual_torque")
        out = {"clips": int(m.sum()), "frames": int(self.num_frames[m].sum()),
               "success": 100.0 * float(self.success[m].mean())}
        out.update({k: float(getattr(self, k)[m].mean()) for k in keys})
        ok = m & self.success
        out["mpjpe_g_success"] = float(self.mpjpe_g[ok].mean()) if ok.any() else float("nan")
        return out


# ---------------------------------------------------------------------------------- inputs
def check_reference(m: Motion, body: BodySpec | None = None, name: str = "motion") -> None:
    """Raise ``ValueError`` unless ``m`` can be imitated: 30 fps, at least :data:`MIN_FRAMES`
    frames, finite, and on the body's skeleton (rest offsets within :data:`MAX_OFFSET_DIFF`)."""
    body = body or default_body()
    if not isinstance(m, Motion):
        raise ValueError(f"{name}: expected a Motion, got {type(m).__name__}")
    if abs(m.fps - SIM_FPS) > 1e-6:
        raise ValueError(f"{name}: expected a motion at {SIM_FPS:g} fps (the policy rate), got {m.fps:g}")
    if m.num_frames < MIN_FRAMES:
        raise ValueError(f"{name}: expected at least {MIN_FRAMES} frames to imitate, got {m.num_frames}")
    for k in ("root_pos", "joint_quat", "offsets"):
        if not np.isfinite(getattr(m, k)).all():
            raise ValueError(f"{name}.{k}: expected finite values, got NaN or inf")
    diff = float(np.abs(m.offsets - body.offsets).max())
    if diff > MAX_OFFSET_DIFF:
        raise ValueError(f"{name}.offsets: expected the simulated body's skeleton (rest offsets within "
                         f"{MAX_OFFSET_DIFF} m), got one {diff:.3f} m away; retarget it onto SMPL first")


def load_motion_file(path: str | Path, body: BodySpec | None = None) -> Motion:
    """A reference at 30 fps from a ``Motion`` .npz or a BVH file (retargeted onto SMPL with the
    Bandai-Namco map, centimetres, Y up), checked by :func:`check_reference`."""
    from ..motion import ops

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"motion: no file at {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            for k in ("root_pos", "joint_quat"):
                if k in z and not np.isfinite(z[k]).all():
                    raise ValueError(f"motion: {path.name} has NaN or inf in {k!r}; expected finite values")
            if "joint_quat" in z and (z["joint_quat"].ndim != 3 or z["joint_quat"].shape[1:] != (skeleton.NUM_JOINTS, 4)):
                raise ValueError(f"motion: {path.name} joint_quat has shape {z['joint_quat'].shape}; expected "
                                 f"(T, {skeleton.NUM_JOINTS}, 4) on the SMPL skeleton (one motion, not a batch)")
        from ..motion.motion import load_motions

        m = load_motions(path)[0]
    elif suffix == ".bvh":
        from ..motion.retarget import retarget_bvh_file

        m = retarget_bvh_file(path).motion
    else:
        raise ValueError(f"motion: expected a .npz or .bvh file, got {path.name!r}")
    if m.num_frames >= 2 and abs(m.fps - SIM_FPS) > 1e-6:
        m = ops.resample(m, SIM_FPS)
    check_reference(m, body)
    return m


def load_policy(policy: ActorCritic | str | Path | None, env_config: ImitationEnvConfig | None = None
                ) -> tuple[ActorCritic | None, ImitationEnvConfig, dict]:
    """The policy, the env settings it was trained with and a description of it.

    ``policy`` is an :class:`ActorCritic`, a folder :func:`.export.load_policy` reads (an exported
    policy, a PPO checkpoint or a run folder; its env settings are used unless ``env_config`` is
    given) or None (zero actions).
    """
    info: dict = {"policy": None, "epoch": None}
    if isinstance(policy, (str, Path)):
        from .export import load_policy as load_policy_folder

        try:
            model, trained_config, meta = load_policy_folder(policy)
        except ValueError as exc:
            raise ValueError(f"policy: {exc}") from exc
        env_config = env_config or trained_config
        info = {"policy": Path(policy).name, "epoch": meta.get("epoch")}
        policy = model
    elif policy is not None and not isinstance(policy, ActorCritic):
        raise ValueError(f"policy: expected an ActorCritic, a checkpoint folder or None, got {type(policy).__name__}")
    if policy is not None and policy.act_dim != ACT_DIM:
        raise ValueError(f"policy: expected act_dim {ACT_DIM}, got {policy.act_dim}")
    return policy, env_config or ImitationEnvConfig(), info


# ---------------------------------------------------------------------------------- rollout
@torch.no_grad()
def imitate(motions: list[Motion], policy: ActorCritic | str | Path | None = None, device: str = "cpu",
            config: ImitationEvalConfig = ImitationEvalConfig(), env_config: ImitationEnvConfig | None = None,
            body: BodySpec | None = None) -> ImitationResult:
    """Track every reference of ``motions`` (30 fps, checked) from its first frame to its last,
    all clips of a batch in parallel (one env each), on ``device`` ("cpu", "cuda:0")."""
    if not isinstance(motions, (list, tuple)) or not motions:
        raise ValueError("motions: expected a non-empty list of Motion")
    body = body or default_body()
    for i, m in enumerate(motions):
        check_reference(m, body, f"motions[{i}]")
    if config.batch_size < 1:
        raise ValueError(f"ImitationEvalConfig.batch_size: expected a positive integer, got {config.batch_size}")
    model, env_config, _ = load_policy(policy, env_config)
    parts = [_imitate_batch(list(motions[a:a + config.batch_size]), model, device, config, env_config, body)
             for a in range(0, len(motions), config.batch_size)]
    return ImitationResult(sum((p.simulated for p in parts), []), sum((p.reference for p in parts), []),
                           np.concatenate([p.success for p in parts]), sum((p.failed_frames for p in parts), []),
                           sum((p.residual_wrench for p in parts), []))


def _imitate_batch(motions, policy, device, config, env_config, body) -> ImitationResult:
    roll = track_clips(motions, policy, env_config, body, device, deterministic=config.deterministic,
                       seed=config.seed, residual=config.residual)
    refs = [Motion(SIM_FPS, m.root_pos, m.joint_quat, body.offsets, m.name, dict(m.meta)) for m in motions]
    success = np.array([len(f) == 0 for f in roll.failed_frames], bool)
    return ImitationResult(roll.simulated, refs, success, roll.failed_frames, roll.residual_wrench)


# ---------------------------------------------------------------------------------- metrics
def _clip_errors(sim: np.ndarray, ref: np.ndarray) -> tuple[float, float, float, float]:
    """(global MPJPE, root-relative MPJPE, velocity error, acceleration error) of one clip's
    joints ``(T, 24, 3)`` [m] -> [mm], [mm], [mm/frame], [mm/frame^2]."""
    g = np.linalg.norm(sim[1:] - ref[1:], axis=-1).mean()
    rs, rr = sim - sim[:, :1], ref - ref[:, :1]
    lo = np.linalg.norm(rs[1:, 1:] - rr[1:, 1:], axis=-1).mean()
    v = np.linalg.norm(np.diff(sim, axis=0) - np.diff(ref, axis=0), axis=-1).mean()
    a = np.linalg.norm(np.diff(sim, 2, axis=0) - np.diff(ref, 2, axis=0), axis=-1).mean()
    return 1e3 * g, 1e3 * lo, 1e3 * v, 1e3 * a


def tracking_metrics(sim_joints: list[np.ndarray], ref_joints: list[np.ndarray], success: np.ndarray,
                     residual_wrench: list[np.ndarray] | None = None) -> TrackingMetrics:
    """Per-clip tracking errors of simulated against reference joints, each ``(T_i, 24, 3)`` [m]
    (T_i >= 3), ``success`` ``(M,)``, ``residual_wrench`` per clip ``(T_i, 6)`` [N, N m] (row 0,
    the start, is not counted; None: no residual)."""
    M = len(sim_joints)
    if M == 0 or len(ref_joints) != M or len(success) != M:
        raise ValueError(f"sim_joints, ref_joints, success: expected the same non-zero number of clips, got "
                         f"{len(sim_joints)}, {len(ref_joints)}, {len(success)}")
    rows, force, torque, frames = [], [], [], []
    for i, (s, r) in enumerate(zip(sim_joints, ref_joints)):
        s, r = np.asarray(s, np.float64), np.asarray(r, np.float64)
        if s.shape != r.shape or s.ndim != 3 or s.shape[1:] != (skeleton.NUM_JOINTS, 3) or s.shape[0] < MIN_FRAMES:
            raise ValueError(f"sim_joints[{i}], ref_joints[{i}]: expected equal shapes (T, 24, 3) with T >= "
                             f"{MIN_FRAMES}, got {s.shape} and {r.shape}")
        rows.append(_clip_errors(s, r))
        frames.append(s.shape[0])
        if residual_wrench is None:
            force.append(0.0)
            torque.append(0.0)
        else:
            w = np.asarray(residual_wrench[i], np.float64)[1:]
            force.append(float(np.linalg.norm(w[:, :3], axis=-1).mean()))
            torque.append(float(np.linalg.norm(w[:, 3:], axis=-1).mean()))
    e = np.array(rows)
    return TrackingMetrics(np.asarray(success, bool), e[:, 0], e[:, 1], e[:, 2], e[:, 3], np.array(force),
                           np.array(torque), np.array(frames))


def result_metrics(res: ImitationResult) -> TrackingMetrics:
    """:func:`tracking_metrics` of an :class:`ImitationResult`."""
    return tracking_metrics([m.joints for m in res.simulated], [m.joints for m in res.reference], res.success,
                            res.residual_wrench)


def save_imitation(res: ImitationResult, i: int, path: str | Path) -> Path:
    """Write clip ``i`` of ``res`` as SIM.npz: the simulated ``Motion`` (its .npz keys) plus
    ``ref_joints`` (T, 24, 3) [m], ``ref_root_pos`` (T, 3), ``ref_joint_quat`` (T, 24, 4),
    ``success`` (bool), ``failed_frames`` (int64), per-frame ``joint_error`` (T,) (mean over the 24
    joints of the world distance [m]; frame 0 is the start), ``root_error`` (T,) [m] and
    ``residual_wrench`` (T, 6) [N, N m]."""
    from ..motion.motion import _atomic_savez

    sim, ref = res.simulated[i], res.reference[i]
    d = sim.to_dict()
    sj, rj = sim.joints, ref.joints
    d.update({
        "ref_joints": rj.astype(np.float32),
        "ref_root_pos": ref.root_pos.astype(np.float32),
        "ref_joint_quat": ref.joint_quat.astype(np.float32),
        "success": np.asarray(bool(res.success[i])),
        "failed_frames": np.asarray(res.failed_frames[i], np.int64),
        "joint_error": np.linalg.norm(sj - rj, axis=-1).mean(-1).astype(np.float32),
        "root_error": np.linalg.norm(sj[:, 0] - rj[:, 0], axis=-1).astype(np.float32),
        "residual_wrench": res.residual_wrench[i].astype(np.float32),
    })
    return _atomic_savez(Path(path), d)


# ---------------------------------------------------------------------------------- corpus
@dataclass
class SplitEvaluation:
    """What :func:`evaluate_imitation` returns for one split and one residual setting."""

    split: str
    residual: bool
    clips: list[dict]
    """the index.json entries evaluated, in order"""
    tracking: TrackingMetrics
    physics_sim: PhysicsMetrics
    """physics metrics of the simulated motions"""
    physics_ref: PhysicsMetrics
    """physics metrics of the references (on the simulated body)"""
    info: dict = field(default_factory=dict)
    """policy name, epoch, device, wall time [s]"""
    num_failures: np.ndarray | None = None
    """(M,) failures (resets onto the reference) per clip"""

    def per_clip(self) -> list[dict]:
        """One row per clip: id, source, frames, success, failures, MPJPEs [mm], residual force [N]."""
        t = self.tracking
        return [{"id": c["id"], "source": c["source"], "frames": int(t.num_frames[i]), "success": bool(t.success[i]),
                 "failures": int(self.num_failures[i]) if self.num_failures is not None else None,
                 "mpjpe_g": float(t.mpjpe_g[i]), "mpjpe_l": float(t.mpjpe_l[i]),
                 "residual_force": float(t.residual_force[i])} for i, c in enumerate(self.clips)]

    def rows(self) -> dict[str, dict[str, float]]:
        """Mean rows: "bandai" (Bandai-Namco clips), "deepmimic" (acrobatics), "all"."""
        src = np.array([c["source"] for c in self.clips])
        groups = {"bandai": np.char.startswith(src, "bandai"), "deepmimic": src == "deepmimic",
                  "all": np.ones(len(src), bool)}
        out = {}
        for g, m in groups.items():
            if not m.any():
                continue
            row = self.tracking.mean(m)
            ps = {k: float(getattr(self.physics_sim, f)[m].mean()) for k, f in _PHYS}
            pr = {k: float(getattr(self.physics_ref, f)[m].mean()) for k, f in _PHYS}
            row.update({f"sim {k}": v for k, v in ps.items()})
            row.update({f"ref {k}": v for k, v in pr.items()})
            out[g] = row
        return out


def _num(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.1f}"


_PHYS = (("Penetrate", "penetrate"), ("Float", "floating"), ("Skate", "skate"), ("Phys-Err", "phys_err"))


def corpus_clips(corpus: str | Path, split: str, max_clips: int | None = None, include_mirrored: bool = False,
                 sources: tuple[str, ...] | None = None) -> list[dict]:
    """The index entries of ``split`` (mirrored copies left out unless ``include_mirrored``;
    only ``sources`` if given), the first ``max_clips`` of each source group (Bandai-Namco,
    DeepMimic) when given."""
    from ..motion.dataset import load_index

    if split not in ("train", "val", "test"):
        raise ValueError(f"split: expected train, val or test, got {split!r}")
    if max_clips is not None and max_clips < 1:
        raise ValueError(f"max_clips: expected a positive integer, got {max_clips}")
    clips = [c for c in load_index(corpus)["clips"] if c["split"] == split and (include_mirrored or not c["mirrored"])]
    if sources is not None:
        clips = [c for c in clips if c["source"] in sources]
    if max_clips is not None:
        bandai = [c for c in clips if c["source"] != "deepmimic"][:max_clips]
        deep = [c for c in clips if c["source"] == "deepmimic"][:max_clips]
        clips = bandai + deep
    if not clips:
        raise ValueError(f"split: no clips of split {split!r} in {corpus}")
    return clips


def evaluate_imitation(corpus: str | Path, split: str = "test", policy: ActorCritic | str | Path | None = SHIPPED_POLICY,
                       device: str = "cpu", config: ImitationEvalConfig = ImitationEvalConfig(),
                       max_clips: int | None = None, include_mirrored: bool = False,
                       body: BodySpec | None = None) -> SplitEvaluation:
    """Imitate every clip of a corpus split at once and score it (tracking and physics metrics).

    ``policy``: an :class:`ActorCritic`, a policy folder (exported, PPO checkpoint or run; default:
    the shipped policy, as ``warp-physdiff eval-imitation``) or None for zero actions (a baseline).
    """
    import time

    body = body or default_body()
    clips = corpus_clips(corpus, split, max_clips, include_mirrored)
    from ..motion.motion import load_motions

    motions = []
    for c in clips:
        m = load_motions(Path(corpus) / c["motion"])[0]
        check_reference(m, body, f"clip {c['id']}")
        motions.append(m)
    model, env_config, info = load_policy(policy)
    t0 = time.perf_counter()
    res = imitate(motions, model, device, config, env_config, body)
    info = dict(info, device=device, wall_s=time.perf_counter() - t0)
    return SplitEvaluation(split, config.residual, clips, result_metrics(res), physics_metrics(res.simulated, body),
                           physics_metrics(res.reference, body), info,
                           np.array([len(f) for f in res.failed_frames]))


def format_tables(evals: list[SplitEvaluation]) -> str:
    """Markdown tables of :meth:`SplitEvaluation.rows` (tracking, then physics)."""
    head = ("| split | residual | clips | frames | success % | MPJPE-g mm | MPJPE-l mm | MPJPE-g (succ.) mm | "
            "vel mm/fr | acc mm/fr^2 | residual F N | residual T N m |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    phys = ["| split | residual | clips | sim Penetrate | sim Float | sim Skate | sim Phys-Err | "
            "ref Penetrate | ref Float | ref Skate | ref Phys-Err |"]
    phys.append("|" + "---|" * (phys[0].count("|") - 1))
    for e in evals:
        for g, r in e.rows().items():
            name = f"{e.split} {g}"
            res = "on" if e.residual else "off"
            lines.append(f"| {name} | {res} | {r['clips']} | {r['frames']} | {r['success']:.1f} | {r['mpjpe_g']:.1f} | "
                         f"{r['mpjpe_l']:.1f} | {_num(r['mpjpe_g_success'])} | {r['vel_err']:.2f} | {r['acc_err']:.2f} | "
                         f"{r['residual_force']:.1f} | {r['residual_torque']:.1f} |")
            phys.append(f"| {name} | {res} | {r['clips']} | " + " | ".join(
                f"{r[f'{w} {k}']:.1f}" for w in ("sim", "ref") for k, _ in _PHYS) + " |")
    return "\n".join(lines) + "\n\n" + "\n".join(phys) + "\n"
