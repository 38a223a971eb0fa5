"""PhysDiff's experiments (the paper's Tables 1-4, Figs. 4-5) on our corpus: markdown tables.

Experiments (``--experiment``):

- ``text``: text-to-motion on the test split: real motion, real motion after one projection (what
  the projection alone does, no diffusion around it), kinematic only, PhysDiff End 4 Space 1,
  post-processing x1 and x3 -- FID, R-Precision, Penetrate, Float, Skate (and the part of it from
  feet touching the ground, ``PhysicsMetrics.skate_touching``), Phys-Err;
- ``action``: action-to-motion, same rows -- Accuracy, FID, Phys-Err;
- ``steps``: number of projection steps (End N Space 1, removed from the earliest steps first)
  -- FID, R-Precision top-3 and Phys-Err, with a PNG plot (``--plot``);
- ``schedules``: Uniform 4, Start 2 End 2, End 4 Space 1/2/3 -- FID, R-Precision, Phys-Err.

The physics metrics of every row, the real one and the kinematic ones included, are measured
the same way: features -> joints (sole offset restored) -> IK on the simulated body's skeleton
-> the body's collision geometry (for simulated rows the simulated motion itself). Conditions are
the test clips' captions (one drawn per clip) or content labels, lengths the clips' (capped at
``--max-seconds``).

    python benchmarks/physdiff_experiments.py --corpus CORPUS --weights W.pt --experiment text --quick
    python benchmarks/physdiff_experiments.py --corpus CORPUS --experiment all --device cuda --num 1024
    # where the text extra is missing (an offline GPU machine): the captions' stored embeddings
    python benchmarks/physdiff_experiments.py --corpus CORPUS --experiment all --device cuda --stored-text-embeddings

``--quick``: 32 conditions, motions of at most 2 s, steps 0,1,2,4,8 -- a small CPU run (any of
these given explicitly, e.g. ``--steps-list``, is kept).
``--repeats R`` samples every row R times (noise seeds ``seed + 1000 r``) and prints mean +- the
95% half-width ``1.96 std / sqrt(R)``; ``--ik-twist heuristic`` runs the projection as it was
before the IK kept the x0's own rotations (docs/physdiff.md, "Where the FID went").
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.metrics import quality
from warp_physdiff.metrics.data import FeatureSet, load_corpus_features, load_normalization, normalization_difference
from warp_physdiff.metrics.evaluation import ProtocolConfig, action_to_motion_scores, text_to_motion_scores
from warp_physdiff.metrics.evaluator import Evaluator
from warp_physdiff.metrics.physics import physics_metrics
from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.diffusion.text_encoder import StoredTextEmbeddings
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler, features_to_ik_motions


def conditions(ref: FeatureSet, n: int, max_frames: int, rng: np.random.Generator, actions: list[str] | None):
    """n (caption, content, frames) triples from distinct test clips (with a caption / known label)."""
    idx = [i for i in range(len(ref.features))
           if (ref.captions[i] if actions is None else ref.contents[i] in actions)]
    if actions is None:
        # distinct caption groups first, so that R-Precision batches can be formed
        by_group: dict[int, list[int]] = {}
        for i in idx:
            by_group.setdefault(int(ref.groups[i]), []).append(i)
        firsts = [v[int(rng.integers(len(v)))] for v in by_group.values()]
        rng.shuffle(firsts)
        rest = [i for i in idx if i not in set(firsts)]
        rng.shuffle(rest)
        idx = (firsts + rest)[:n]
    else:
        rng.shuffle(idx)
        idx = idx[:n]
    caps = [ref.captions[i][int(rng.integers(len(ref.captions[i])))] if ref.captions[i] else "" for i in idx]
    frames = [int(min(len(ref.features[i]), max_frames)) for i in idx]
    return idx, caps, [ref.contents[i] for i in idx], frames


def sample_row(sampler: PhysDiffSampler, schedule: str, texts, actions, frames, batch: int, seed: int):
    """Features, physics metrics, success and seconds of one row, sampled in batches."""
    feats, pm, ok, secs = [], [], [], 0.0
    fps = sampler.fps
    for a in range(0, len(frames), batch):
        sl = slice(a, a + batch)
        t = time.perf_counter()
        r = sampler.sample(texts[sl] if texts else None, actions[sl] if actions else None,
                           seconds=[f / fps for f in frames[sl]], seed=seed + a, schedule=schedule)
        secs += time.perf_counter() - t
        feats += r.features
        pm.append(r.metrics)
        ok.append(r.final_success if r.final_success is not None else np.ones(len(r.features), bool))
    from warp_physdiff.metrics.physics import PhysicsMetrics

    return feats, PhysicsMetrics.concatenate(pm), np.concatenate(ok), secs


def real_row(ref: FeatureSet, idx, frames, body, sole_offset: float, keep_rotations: bool = True):
    feats = [ref.features[i][:f] for i, f in zip(idx, frames)]
    motions = features_to_ik_motions(feats, 20.0, body.offsets, sole_offset, keep_rotations=keep_rotations)
    return feats, physics_metrics(motions, body=body)


def real_projected_row(sampler: PhysDiffSampler, ref: FeatureSet, idx, frames, batch: int):
    """Features, physics metrics, success and seconds of the real test clips after one physics
    projection each (the sampler's own hook work, :meth:`PhysDiffSampler.project_features`):
    what the projection alone does to real motion, with no diffusion around it."""
    from warp_physdiff.metrics.physics import PhysicsMetrics

    real = [ref.features[i][:f] for i, f in zip(idx, frames)]
    feats, pm, ok, secs = [], [], [], 0.0
    for a in range(0, len(real), batch):
        t = time.perf_counter()
        motions, new, success, _ = sampler.project_features(real[a:a + batch])
        secs += time.perf_counter() - t
        feats += new
        pm.append(physics_metrics(motions, body=sampler.projector.body, config=sampler.config.metrics))
        ok.append(np.asarray(success, bool))
    return feats, PhysicsMetrics.concatenate(pm), np.concatenate(ok), secs


def fmt(x, d=2):
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{d}f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder with features/ (prepare-data + prepare-features)")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--evaluator", default="", help="evaluator folder (default: the shipped one)")
    p.add_argument("--experiment", default="text", choices=["text", "action", "steps", "schedules", "all"])
    p.add_argument("--num", type=int, default=256, help="conditions (test clips) per row")
    p.add_argument("--max-seconds", type=float, default=9.8, help="cap on motion lengths [s]")
    p.add_argument("--steps-list", default="0,1,2,4,8,16,50", help="projection counts of the steps experiment")
    p.add_argument("--batch", type=int, default=256, help="samples per sampler call")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plot", default="", help="PNG of the steps experiment")
    p.add_argument("--json", default="", help="write the rows as JSON too")
    p.add_argument("--quick", action="store_true",
                   help="32 conditions, <= 2 s, steps 0,1,2,4,8, batch 32 (CPU); options given explicitly win")
    p.add_argument("--repeats", type=int, default=1, help="samplings per row (mean and 95%% half-width)")
    p.add_argument("--ik-twist", default="kept", choices=["kept", "heuristic"],
                   help="IK of the projection: keep the x0's own rotations where positions leave them free, or not")
    p.add_argument("--stored-text-embeddings", action="store_true",
                   help="take caption embeddings from CORPUS/text_emb.npy (embed-captions) instead of the text "
                        "encoder: for a machine without the text extra")
    args = p.parse_args()
    if args.repeats < 1:
        p.error("--repeats: expected at least 1")
    if args.quick:  # the quick values for what the command line left at its defaults
        for name, value in (("num", 32), ("max_seconds", 2.0), ("steps_list", "0,1,2,4,8"), ("batch", 32)):
            if getattr(args, name) == p.get_default(name):
                setattr(args, name, value)
    torch.manual_seed(args.seed)
    stored = StoredTextEmbeddings.from_corpus(args.corpus) if args.stored_text_embeddings else None
    gen = MotionGenerator.from_checkpoint(args.weights or None, device=args.device, text_encoder=stored)
    proj = PhysicsProjector(args.policy or SHIPPED_POLICY,
                            device="cuda:0" if args.device == "cuda" else args.device, config=ProjectorConfig(batch_size=1024))
    sampler = PhysDiffSampler(gen, proj, PhysDiffConfig(progress=False, keep_rotations=args.ik_twist == "kept"))
    ev = Evaluator.load(args.evaluator or None)
    if stored is not None:
        ev.text_embed = stored.encode
    ref = load_corpus_features(args.corpus, "test")
    # the evaluator must have been trained on this corpus's features (raises otherwise); the
    # denoiser is compared too: trained on features of another build, its samples are scored
    # against references of another definition and FID / R-Precision mix the two
    corpus_mean, corpus_std = load_normalization(args.corpus)
    ev.check_normalization(corpus_mean, corpus_std)
    worst, d_mean, d_std, group = normalization_difference(gen.bundle.mean, gen.bundle.std, corpus_mean, corpus_std)
    stats_line = (f"denoiser vs corpus feature statistics: largest difference at feature {worst} ({group}), "
                  f"mean {d_mean:.3g} std, std {d_std:.3g}")
    if max(d_mean, d_std) > 1e-3:
        stats_line = ("WARNING: the denoiser was trained on features with other statistics than this corpus's "
                      f"(feature {worst}, {group}: mean off by {d_mean:.3g} corpus std, std by {d_std:.3g}); "
                      "FID and R-Precision compare its samples with references of another feature build")
    proto = ProtocolConfig(repeats=1, batch_size=32 if args.num >= 32 else max(2, args.num))
    rng = np.random.default_rng(args.seed)
    max_frames = int(min(gen.max_frames, round(args.max_seconds * gen.fps)))
    exps = ["text", "action", "steps", "schedules"] if args.experiment == "all" else [args.experiment]
    header = (f"weights: {args.weights or 'shipped'}; policy epoch {proj.policy_info.get('epoch', '?')}; "
              f"{args.num} test conditions, <= {max_frames / gen.fps:g} s; 50 steps; device {args.device}; "
              f"IK twist {args.ik_twist}; {args.repeats} repetition(s)")
    print(header)
    print(stats_line + "\n")
    out_rows: dict[str, list] = {}

    def text_scores(feats, caps, rep=0):
        fs = FeatureSet([np.asarray(f, np.float32) for f in feats], [[c] for c in caps], [""] * len(feats))
        return text_to_motion_scores(ev, ref, fs, np.random.default_rng(args.seed + rep), proto, with_multimodality=False)

    def cell(r, key, d):
        """``mean`` or ``mean +- half-width`` of a row's metric over its repetitions."""
        v = r.get(key)
        if v is None or not np.isfinite(v):
            return "-"
        h = r.get(key + " +-")
        return f"{v:.{d}f}" if not h else f"{v:.{d}f} +- {h:.{d}f}"

    for exp in exps:
        rows = []
        if exp in ("text", "steps", "schedules"):
            idx, caps, contents, frames = conditions(ref, args.num, max_frames, rng, None)
            texts, acts = caps, None
        else:
            known = [a for a in gen.bundle.actions if a in set(ev.classes)]
            idx, caps, contents, frames = conditions(ref, args.num, max_frames, rng, known)
            texts, acts = None, contents
        if exp in ("text", "action"):
            schedules = [("Real motion", None), ("Real motion, projected x1", "real_projected"), ("Kinematic only", "none"), ("PhysDiff End 4 Space 1", "end4"),
                         ("Post-processing x1", "post1"), ("Post-processing x3", "post3")]
        elif exp == "steps":
            schedules = [(f"{n} projection steps", f"end{n}" if n else "none") for n in map(int, args.steps_list.split(","))]
        else:
            schedules = [("Uniform 4", "uniform4"), ("Start 2, End 2", "start2end2"), ("End 4, Space 3", "end4space3"),
                         ("End 4, Space 2", "end4space2"), ("End 4, Space 1", "end4")]
        for name, sched in schedules:
            reps: list[dict] = []
            for rep in range(args.repeats):
                if sched is None:
                    feats, pm = real_row(ref, idx, frames, proj.body, sampler.config.sole_offset,
                                         sampler.config.keep_rotations)
                    ok, secs = np.ones(len(feats), bool), 0.0
                elif sched == "real_projected":
                    feats, pm, ok, secs = real_projected_row(sampler, ref, idx, frames, args.batch)
                else:
                    feats, pm, ok, secs = sample_row(sampler, sched, texts, acts, frames, args.batch,
                                                     args.seed + 1000 * rep)
                if exp == "action":
                    fs = FeatureSet([np.asarray(f, np.float32) for f in feats], [[] for _ in feats], list(contents))
                    q = action_to_motion_scores(ev, ref, fs, np.random.default_rng(args.seed + rep), proto)
                else:
                    q = text_scores(feats, caps, rep)
                m = pm.mean()
                reps.append({**{k: float(v) for k, v in q.items()}, **{k: m[k] for k in ("Penetrate", "Float", "Skate", "Skate (feet touching)", "Phys-Err")},
                             "success": float(ok.mean()) if sched not in (None, "none") else None, "seconds": secs})
            row = {"row": name, "schedule": sched, "repeats": [dict(r) for r in reps]}
            for k in reps[0]:
                vals = [r[k] for r in reps if r[k] is not None and np.isfinite(r[k])]
                if not vals:
                    row[k] = None
                    continue
                mean, half = quality.confidence_interval(vals)
                row[k] = sum(r[k] for r in reps) if k == "seconds" else mean
                if args.repeats > 1 and k != "seconds":
                    row[k + " +-"] = half
            rows.append(row)
            print(f"  [{exp}] {name}: done in {row['seconds']:.0f} s", flush=True)
        out_rows[exp] = rows
        print(f"\n### {exp}\n")
        if exp == "action":
            print("| | Accuracy | FID | Penetrate | Float | Skate | of it touching | Phys-Err | projection ok |\n"
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|")
            for r in rows:
                print(f"| {r['row']} | {cell(r, 'Accuracy', 3)} | {cell(r, 'FID', 2)} | {cell(r, 'Penetrate', 1)} | "
                      f"{cell(r, 'Float', 1)} | {cell(r, 'Skate', 1)} | {cell(r, 'Skate (feet touching)', 1)} | "
                      f"{cell(r, 'Phys-Err', 1)} | {cell(r, 'success', 2)} |")
        else:
            print("| | FID | R-Prec top-1 | top-3 | Penetrate | Float | Skate | of it touching | Phys-Err | projection ok |\n"
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
            for r in rows:
                print(f"| {r['row']} | {cell(r, 'FID', 2)} | {cell(r, 'R-Prec top-1', 3)} | {cell(r, 'R-Prec top-3', 3)} | "
                      f"{cell(r, 'Penetrate', 1)} | {cell(r, 'Float', 1)} | {cell(r, 'Skate', 1)} | "
                      f"{cell(r, 'Skate (feet touching)', 1)} | {cell(r, 'Phys-Err', 1)} | {cell(r, 'success', 2)} |")
        print()
        if exp == "steps" and args.plot:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            n = [int(s) for s in args.steps_list.split(",")]
            fig, ax = plt.subplots(1, 3, figsize=(11, 3.2))
            for a_, key in zip(ax, ("FID", "R-Prec top-3", "Phys-Err")):
                a_.plot(n, [r[key] for r in rows], "o-")
                a_.set_xlabel("projection steps")
                a_.set_title(key + (" [mm]" if key == "Phys-Err" else ""))
                a_.set_xscale("symlog", linthresh=1)
            fig.tight_layout()
            Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(args.plot, dpi=90)
            print(f"plot: {args.plot}")
    if args.json:
        Path(args.json).write_text(json.dumps({"header": header, "feature_statistics": stats_line, "rows": out_rows}, indent=1))


if __name__ == "__main__":
    main()
