"""Which feature groups carry the FID change of one physics projection: a markdown table.

Samples kinematic motions for test conditions (as ``physdiff_experiments.py`` draws them), projects
each once (post-processing x1, :meth:`PhysDiffSampler.project_features`), and scores, besides the
kinematic set K and the projected set P, the set K takes through the projection's geometry
alone (features -> joints -> IK -> features, no simulation), the hybrids that take one feature group
(``humanml3d.FEATURE_SLICES``: root rotation / linear velocity, root height, joint positions
``ric``, rotations ``rot6d``, joint velocities ``local_vel``, foot contacts) from the other set:
``P with K's g`` and ``K with P's g``. The sets are paired (the same motions, frame for frame),
and every row is scored with the same evaluator random stream, so the differences between rows
are not sampling noise of the motions. Action conditions by default (the action-to-motion FID
is where PhysDiff misses its FID target), ``--task text`` for captions.

    python benchmarks/projection_fid_attribution.py --corpus CORPUS --num 64 --max-seconds 3
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import torch

from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.metrics.data import FeatureSet, load_corpus_features
from warp_physdiff.metrics.evaluation import ProtocolConfig, action_to_motion_scores, text_to_motion_scores
from warp_physdiff.metrics.evaluator import Evaluator
from warp_physdiff.motion.humanml3d import FEATURE_SLICES
from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler, features_to_ik_motions, motions_to_features


def _experiments_module():
    """``physdiff_experiments.py`` beside this file (its condition drawing is reused as is)."""
    path = Path(__file__).with_name("physdiff_experiments.py")
    spec = importlib.util.spec_from_file_location("physdiff_experiments", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def swap(dst: list[np.ndarray], src: list[np.ndarray], group: slice, frames: slice = slice(None)) -> list[np.ndarray]:
    """``dst`` with the columns ``group`` of ``src`` in the rows ``frames`` (all by default; frame
    counts must agree per motion)."""
    out = []
    for d, s in zip(dst, src):
        if len(d) != len(s):
            raise ValueError(f"paired motions: expected equal frame counts, got {len(d)} and {len(s)}")
        d = np.array(d, np.float32, copy=True)
        d[frames, group] = s[frames, group]
        out.append(d)
    return out


def yaw_rate_statistics(motions: list[np.ndarray]) -> tuple[float, float]:
    """``(mean |yaw rate| of the first frame, std of the yaw rate of frames 1.. about each motion's
    mean)`` [rad per frame] of raw feature sequences (``root_rot_vel``)."""
    col = FEATURE_SLICES["root_rot_vel"].start
    first = float(np.mean([abs(m[0, col]) for m in motions]))
    rest = np.concatenate([m[1:, col] - m[1:, col].mean() for m in motions if len(m) > 1])
    return first, float(rest.std())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder with features/ (prepare-data)")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--task", default="action", choices=["action", "text"])
    p.add_argument("--num", type=int, default=64, help="conditions (test clips)")
    p.add_argument("--max-seconds", type=float, default=3.0, help="cap on motion lengths [s]")
    p.add_argument("--batch", type=int, default=64, help="samples per sampler call")
    p.add_argument("--repeats", type=int, default=1, help="noise seeds (seed + 1000 r); rows are means over them")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    if args.num < 2:
        p.error("--num: expected at least 2 conditions")
    if args.repeats < 1:
        p.error("--repeats: expected at least 1")
    exp = _experiments_module()
    torch.manual_seed(args.seed)
    gen = MotionGenerator.from_checkpoint(args.weights or None, device=args.device)
    proj = PhysicsProjector(args.policy or SHIPPED_POLICY, device="cuda:0" if args.device == "cuda" else args.device,
                            config=ProjectorConfig(batch_size=1024))
    sampler = PhysDiffSampler(gen, proj, PhysDiffConfig(progress=False))
    ev = Evaluator.load(None)
    ref = load_corpus_features(args.corpus, "test")
    rng = np.random.default_rng(args.seed)
    max_frames = int(min(gen.max_frames, round(args.max_seconds * gen.fps)))
    known = [a for a in gen.bundle.actions if a in set(ev.classes)] if args.task == "action" else None
    idx, caps, contents, frames = exp.conditions(ref, args.num, max_frames, rng, known)
    texts, acts = (None, contents) if args.task == "action" else (caps, None)
    proto = ProtocolConfig(repeats=1, batch_size=32 if args.num >= 32 else max(2, args.num))
    key = "FID"

    def score(feats, rep):
        fs = FeatureSet([np.asarray(f, np.float32) for f in feats], [[c] for c in caps], list(contents))
        r = np.random.default_rng(args.seed + rep)
        if args.task == "action":
            return action_to_motion_scores(ev, ref, fs, r, proto)
        return text_to_motion_scores(ev, ref, fs, r, proto, with_multimodality=False)

    through_ik = "K through IK and features, no simulation"
    names = ["K (kinematic)", "P (projected once)", through_ik]
    names += [f"P with K's {g}" for g in FEATURE_SLICES] + [f"K with P's {g}" for g in FEATURE_SLICES]
    names += ["P with K's root_rot_vel, first frame only", "P with K's root_rot_vel, frames 1.. only"]
    table: dict[str, list[float]] = {n: [] for n in names}
    yaw: dict[str, list[tuple[float, float]]] = {"captured test clips": [], "K (kinematic)": [], "P (projected once)": [],
                                                 through_ik: []}
    real = [np.asarray(ref.features[i][:f], np.float32) for i, f in zip(idx, frames)]

    def through_ik_features(feats):
        """``feats`` through the projection's geometry alone: features -> joints -> IK rotations
        (the motions the policy is given) -> features, as project_features turns them."""
        kin = features_to_ik_motions(feats, sampler.fps, proj.body.offsets, sampler.config.sole_offset, sampler.config.ik,
                                     extend=1, keep_rotations=sampler.config.keep_rotations)
        return [np.asarray(f, np.float32) for f in motions_to_features(kin, [len(f) for f in feats])]

    real_ik = "captured test clips through IK and features"
    yaw[real_ik] = [yaw_rate_statistics(through_ik_features([r.astype(np.float64) for r in real]))]
    t0 = time.perf_counter()
    for rep in range(args.repeats):
        seed = args.seed + 1000 * rep
        K = []
        for a in range(0, len(frames), args.batch):
            sl = slice(a, a + args.batch)
            r = sampler.sample(texts[sl] if texts else None, acts[sl] if acts else None,
                               seconds=[f / gen.fps for f in frames[sl]], seed=seed + a, schedule="none")
            K += [np.asarray(f, np.float32) for f in r.features]
        P = []
        for a in range(0, len(K), args.batch):
            _, new, _, _ = sampler.project_features(K[a:a + args.batch])
            P += [np.asarray(f, np.float32) for f in new]
        KI = through_ik_features(K)  # the projection's geometry without its simulation
        sets = {"K (kinematic)": K, "P (projected once)": P, through_ik: KI}
        for g, sl in FEATURE_SLICES.items():
            sets[f"P with K's {g}"] = swap(P, K, sl)
            sets[f"K with P's {g}"] = swap(K, P, sl)
        # the root's yaw rate of the first frame (the turn from the first frame's own facing to
        # the smoothed facing of the second, humanml3d.joints_to_features) apart from the rest
        sets["P with K's root_rot_vel, first frame only"] = swap(P, K, FEATURE_SLICES["root_rot_vel"], slice(0, 1))
        sets["P with K's root_rot_vel, frames 1.. only"] = swap(P, K, FEATURE_SLICES["root_rot_vel"], slice(1, None))
        for n in names:
            table[n].append(float(score(sets[n], rep)[key]))
        for n, m in (("captured test clips", real), ("K (kinematic)", K), ("P (projected once)", P), (through_ik, KI)):
            yaw[n].append(yaw_rate_statistics(m))
        print(f"  repeat {rep + 1}/{args.repeats} done at {time.perf_counter() - t0:.0f} s", flush=True)
    k = float(np.mean(table["K (kinematic)"]))
    pr = float(np.mean(table["P (projected once)"]))
    print(f"\n{args.task}, {len(frames)} conditions, <= {max_frames / gen.fps:g} s, {args.repeats} seed(s); "
          f"policy epoch {proj.policy_info.get('epoch', '?')}\n")
    print(f"| set | {key} | minus K | share of P - K |\n|---|---:|---:|---:|")
    for n in names:
        v = float(np.mean(table[n]))
        share = (v - k) / (pr - k) if abs(pr - k) > 1e-9 else float("nan")
        print(f"| {n} | {v:.2f} | {v - k:+.2f} | {share:+.2f} |")
    print("\n| motions | first frame's mean abs yaw rate [rad/frame] | frames 1..: std about each motion's mean [rad/frame] |\n"
          "|---|---:|---:|")
    for n, v in yaw.items():
        first, rest = np.mean(v, axis=0)
        print(f"| {n} | {first:.4f} | {rest:.5f} |")


if __name__ == "__main__":
    main()
