"""Where one PhysDiff projection's time goes, stage by stage, at batch 1, 16 and 256.

Usage (the package importable)::

    python benchmarks/projection_host_time.py                     # CPU: batch 1, 16, 256; 4 s and 9.8 s
    python benchmarks/projection_host_time.py --quick             # CPU: batch 1 and 16, 4 s only
    python benchmarks/projection_host_time.py --batch 256 --seconds 4 --profile 25   # + cProfile, top 25
    python benchmarks/projection_host_time.py --device cuda                          # GPU, graphed control step (the default)
    python benchmarks/projection_host_time.py --batch 256 --seconds 4 --threads 1    # torch on one CPU thread

Each timed call is :meth:`~warp_physdiff.physdiff.PhysDiffSampler.project_x0`, the exact work
the sampler's x0 hook does at a scheduled denoising step: raw x0 features (B, T, 263) at 20 fps
-> world joints (``recover_from_ric``, sole offset, the features' own rotations) -> IK ->
Motions -> 20 to 30 fps -> :class:`~warp_physdiff.imitation.PhysicsProjector` (reference
library, env, first reset, the control loop, recording) -> 30 to 20 fps -> features, written
back into x0. The time of each stage is measured by wrapping the functions that do it (each
wrapper's time is its own, without the wrapped stages inside it); what no stage claims is
"other". ``--device cuda`` synchronises the device at each stage's start and end (not inside a
CUDA graph capture); on CUDA the control step is one graph replay (``ProjectorConfig.cuda_graph``,
the default; ``--eager-projection`` turns it off), so the policy's time is part of "control:
simulation + env" there.

x0: HumanML3D features of synthetic walking strides (eight distinct strides, each sample with
its own seeded noise of 0.005 on every feature), or with ``--corpus DIR`` the test split's
features of a corpus folder (``DIR/features/<id>.npy``, clips at least as long as asked, cut).
The policy is the shipped one (``--policy random``: the shipped architecture with seeded random
weights; it fails more often, which exercises the resets). The first call per case is a warm-up
(Warp module loading, torch lazy init; on CUDA the graph captures) and is not timed;
then ``--repeats`` calls are timed and their mean printed, as a markdown table in seconds.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from warp_physdiff import physdiff
from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.imitation import env as env_mod
from warp_physdiff.imitation import library as library_mod
from warp_physdiff.imitation import projector as projector_mod
from warp_physdiff.imitation import tracking as tracking_mod
from warp_physdiff.imitation.env import ImitationEnvConfig
from warp_physdiff.imitation.export import SHIPPED_POLICY, load_policy
from warp_physdiff.imitation.observation import observation_dim
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.motion import humanml3d
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler
from warp_physdiff.policy import ActorCritic

STAGES = ["features -> joints", "IK", "resample 20 -> 30 fps", "library build", "env creation", "first reset",
          "control: policy", "control: simulation + env", "recording", "resample 30 -> 20 fps",
          "motions -> features", "other"]


class StageClock:
    """Exclusive wall time per stage of wrapped functions (nested wrapped calls are not counted twice)."""

    def __init__(self, device: str) -> None:
        self.times: dict[str, float] = defaultdict(float)
        self.cuda = device.startswith("cuda")
        self._stack: list[list] = []
        self._undo: list = []

    def _sync(self) -> None:
        if self.cuda and not torch.cuda.is_current_stream_capturing():
            torch.cuda.synchronize()

    def timed(self, fn, stage):
        """``fn`` wrapped; ``stage`` is a name or a function of the call's arguments giving one."""
        clock = self

        def wrapper(*args, **kwargs):
            name = stage(*args, **kwargs) if callable(stage) else stage
            clock._sync()
            t0 = time.perf_counter()
            clock._stack.append([name, 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                clock._sync()
                dt = time.perf_counter() - t0
                _, inner = clock._stack.pop()
                clock.times[name] += dt - inner
                if clock._stack:
                    clock._stack[-1][1] += dt

        return wrapper

    def patch(self, obj, attr: str, stage) -> None:
        """Wrap ``obj.attr`` (when it exists) until :meth:`restore`."""
        if not hasattr(obj, attr):
            return
        orig = getattr(obj, attr)
        raw = obj.__dict__.get(attr, orig) if isinstance(obj, type) else orig
        if isinstance(raw, (staticmethod, classmethod)):
            return
        setattr(obj, attr, self.timed(orig, stage))
        self._undo.append((obj, attr, raw))

    def restore(self) -> None:
        for obj, attr, raw in reversed(self._undo):
            setattr(obj, attr, raw)
        self._undo.clear()


def _resample_stage(motion, fps, *a, **k):
    if isinstance(fps, (list, tuple)):
        fps = fps[0] if fps else 30.0
    return "resample 20 -> 30 fps" if abs(float(fps) - 30.0) < 1e-9 else "resample 30 -> 20 fps"


def instrument(clock: StageClock, sampler: PhysDiffSampler) -> None:
    """Wrap the functions of every stage (the names that exist in this version of the package)."""
    clock.patch(PhysDiffSampler, "project_x0", "other")
    clock.patch(physdiff, "features_to_ik_motions", "features -> joints")
    clock.patch(physdiff, "_features_to_joints_batch", "features -> joints")
    clock.patch(physdiff, "ik_from_joints", "IK")
    clock.patch(projector_mod, "resample", _resample_stage)
    clock.patch(projector_mod, "resample_batch", _resample_stage)
    clock.patch(library_mod.MotionLibrary, "__init__", "library build")
    clock.patch(library_mod.MotionLibrary, "refill", "library build")
    clock.patch(env_mod.ImitationEnv, "__init__", "env creation")
    clock.patch(tracking_mod.TrackingLoop, "_start", "first reset")
    clock.patch(tracking_mod.TrackingLoop, "step", "control: simulation + env")
    clock.patch(tracking_mod.TrackingLoop, "result", "recording")
    clock.patch(tracking_mod.TrackingLoop, "result_arrays", "recording")
    clock.patch(physdiff, "motions_to_features", "motions -> features")
    clock.patch(physdiff, "_motions_to_features_batch", "motions -> features")
    pol = sampler.projector.policy
    if pol is not None:
        pol.act = clock.timed(pol.act, "control: policy")


# ----------------------------------------------------------------------------- inputs
def _stride(k: int, T: int) -> Motion:
    """A synthetic walking stride of T frames at 20 fps, variant ``k`` (frequency, turn rate)."""
    t = np.arange(T) / 20.0
    f = 1.0 + 0.1 * k
    q = np.tile(rot.quat_identity((24,)), (T, 1, 1))
    y = np.array([0.0, 1.0, 0.0])
    swing = 0.35 * np.sin(2 * np.pi * f * t)
    q[:, 1] = rot.quat_from_axis_angle(y, -swing)
    q[:, 2] = rot.quat_from_axis_angle(y, swing)
    q[:, 4] = rot.quat_from_axis_angle(y, 0.3 + 0.3 * np.sin(2 * np.pi * f * t + 1.0))
    q[:, 5] = rot.quat_from_axis_angle(y, 0.3 - 0.3 * np.sin(2 * np.pi * f * t + 1.0))
    q[:, 16] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), -1.2 + 0.2 * swing)
    q[:, 17] = rot.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), 1.2 + 0.2 * swing)
    yaw = 0.05 * (k - 3.5) * t
    q[:, 0] = rot.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    root = np.stack([np.cumsum(np.cos(yaw)) * 0.05, np.cumsum(np.sin(yaw)) * 0.05, np.full(T, 0.93)], -1)
    return Motion(20.0, root, q)


def synthetic_x0(batch: int, rows: int, seed: int) -> np.ndarray:
    """(batch, rows, 263) raw features of synthetic strides (8 distinct) plus seeded noise."""
    base = [humanml3d.motion_to_features(_stride(k, rows + 1))[0][:rows] for k in range(8)]
    rng = np.random.default_rng(seed)
    x0 = np.stack([base[b % 8] for b in range(batch)])
    return (x0 + 0.005 * rng.standard_normal(x0.shape)).astype(np.float32)


def corpus_x0(corpus: Path, batch: int, rows: int) -> np.ndarray:
    """(batch, rows, 263) raw features of the corpus's test clips of at least ``rows`` rows, cut."""
    index = json.loads((corpus / "index.json").read_text())
    feats = []
    for c in index["clips"]:
        if c["split"] != "test":
            continue
        p = corpus / "features" / f"{c['id']}.npy"
        if p.is_file():
            f = np.load(p)
            if len(f) >= rows:
                feats.append(f[:rows])
        if len(feats) >= batch:
            break
    if not feats:
        raise ValueError(f"--corpus: no test clip of at least {rows} feature rows in {str(corpus)!r}")
    return np.stack([feats[b % len(feats)] for b in range(batch)]).astype(np.float32)


# ----------------------------------------------------------------------------- the run
def make_sampler(device: str, policy: str, cuda_graph: bool) -> PhysDiffSampler:
    gen = MotionGenerator.from_checkpoint(None, device="cpu" if device == "cpu" else "cuda")
    if policy == "random":
        torch.manual_seed(0)
        _, env_cfg, _ = load_policy(SHIPPED_POLICY, device="cpu")
        pol = ActorCritic(observation_dim(env_cfg.num_future_frames), 75, hidden=(1024, 1024, 512))
    else:
        pol, env_cfg, _ = load_policy(SHIPPED_POLICY, device="cpu")
    sim_device = "cuda:0" if device.startswith("cuda") else "cpu"
    proj = PhysicsProjector(pol, env_config=env_cfg, device=sim_device,
                            config=ProjectorConfig(batch_size=1024, cuda_graph=cuda_graph))
    return PhysDiffSampler(gen, proj, PhysDiffConfig(progress=False))


def time_case(sampler: PhysDiffSampler, x0: np.ndarray, repeats: int, device: str,
              profile: int = 0) -> dict[str, float]:
    """Mean seconds per stage of ``repeats`` timed hook calls (after one warm-up)."""
    dev = "cpu" if device == "cpu" else "cuda"
    x = torch.as_tensor(x0, device=dev)
    frames = [x0.shape[1]] * x0.shape[0]
    sampler.project_x0(x, frames)  # warm-up
    clock = StageClock(device)
    instrument(clock, sampler)
    total = 0.0
    prof = cProfile.Profile() if profile else None
    try:
        for _ in range(repeats):
            if dev == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            if prof is not None:
                prof.enable()
            sampler.project_x0(x, frames)
            if prof is not None:
                prof.disable()
            if dev == "cuda":
                torch.cuda.synchronize()
            total += time.perf_counter() - t0
    finally:
        clock.restore()
        pol = sampler.projector.policy
        if pol is not None and "act" in pol.__dict__:
            del pol.act
    out = {k: v / repeats for k, v in clock.times.items()}
    out["total"] = total / repeats
    if prof is not None:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(profile)
        out["_profile"] = s.getvalue()
    return out


def table(rows: list[tuple[str, dict]]) -> str:
    head = "| stage [s] | " + " | ".join(name for name, _ in rows) + " |"
    lines = [head, "|---|" + "---:|" * len(rows)]
    for st in STAGES:
        lines.append(f"| {st} | " + " | ".join(f"{r.get(st, 0.0):.3f}" for _, r in rows) + " |")
    host = [sum(v for k, v in r.items() if k in STAGES and not k.startswith("control")) for _, r in rows]
    lines.append("| **non-simulation (all but control)** | " + " | ".join(f"**{h:.3f}**" for h in host) + " |")
    lines.append("| **total** | " + " | ".join(f"**{r['total']:.3f}**" for _, r in rows) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", help="'cpu' or 'cuda'")
    ap.add_argument("--batch", type=int, nargs="+", default=None, help="batch sizes (default 1 16 256)")
    ap.add_argument("--seconds", type=float, nargs="+", default=None, help="motion lengths [s] (default 4 9.8)")
    ap.add_argument("--quick", action="store_true", help="batch 1 and 16, 4 s only")
    ap.add_argument("--repeats", type=int, default=1, help="timed calls per case")
    ap.add_argument("--policy", choices=("shipped", "random"), default="shipped")
    ap.add_argument("--corpus", type=Path, default=None, help="corpus folder: x0 from its test-split features")
    ap.add_argument("--eager-projection", action="store_true", help="ProjectorConfig.cuda_graph=False (the graph is CUDA only)")
    ap.add_argument("--profile", type=int, default=0, help="print cProfile's top N functions (own time) per case")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    args = ap.parse_args(argv)
    if args.threads < 0:
        raise ValueError(f"--threads: expected >= 0, got {args.threads}")
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device not in ("cpu", "cuda") and not args.device.startswith("cuda:"):
        raise ValueError(f"--device: expected 'cpu' or 'cuda', got {args.device!r}")
    if args.device != "cpu" and not torch.cuda.is_available():
        print("no CUDA device", file=sys.stderr)
        return 2
    batches = args.batch or ([1, 16] if args.quick else [1, 16, 256])
    seconds = args.seconds or ([4.0] if args.quick else [4.0, 9.8])
    if any(b < 1 for b in batches) or any(s <= 0.1 for s in seconds) or args.repeats < 1:
        raise ValueError("--batch, --seconds, --repeats: expected positive values (seconds > 0.1)")
    cuda_graph = not args.eager_projection and args.device.startswith("cuda")
    sampler = make_sampler(args.device, args.policy, cuda_graph)
    rows = []
    for sec in seconds:
        n = int(round(sec * 20.0))
        for b in batches:
            x0 = corpus_x0(args.corpus, b, n) if args.corpus else synthetic_x0(b, n, args.seed)
            r = time_case(sampler, x0, args.repeats, args.device, args.profile)
            rows.append((f"B={b}, {sec:g} s", r))
            print(f"batch {b}, {sec:g} s ({n} rows at 20 fps): {r['total']:.3f} s", file=sys.stderr, flush=True)
            if "_profile" in r:
                print(r.pop("_profile"))
    print(f"\ndevice {args.device}{' (CUDA graph)' if cuda_graph else ''}, policy {args.policy}, "
          f"torch threads {torch.get_num_threads()}, "
          f"x0 {'corpus test split' if args.corpus else 'synthetic strides'}, mean of {args.repeats} call(s)\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
