"""Where the physics projection moves motions in the evaluator's eyes: FID, R-Precision and the
feature groups, with real test motions and (``--generated``) with the denoiser's samples.

Real test motions (no diffusion; the first ``--max-seconds`` of each clip, its features made on
that window) go through the projection's steps and come back as features:

- ``IK -> FK``: features -> joints (sole offset restored) -> IK on the simulated body -> forward
  kinematics -> features (the conversion alone, no simulator);
- ``sim``: the same motions tracked by the policy in the simulator (20 -> 30 -> 20 fps), with the
  residual root wrench on or off;

each with the IK choosing the rotations joint positions leave free by its heuristics
(``heuristic twist``) or keeping the features' own 6D rotations there (``kept twist``, the
sampler's default since this benchmark). Columns: FID against the whole test split and against
the input motions themselves, R-Precision (batches of 32), the fraction of motions tracked without
a fall (the humanoid reset onto the reference), resets per motion, the env's mean joint error,
and Phys-Err of the result.

The group table: per feature group, the RMS change (in units of the corpus std of the group) and
its mean (bias), and how far the evaluator's embedding moves when only that group of the input is
replaced by the projected one (``shift``: mean paired embedding distance; ``FID``: FID between
input and hybrid), and when only that group of the projected motion is put back to the input's.

``--generated``: the shipped denoiser's kinematic samples for test captions, and PhysDiff End 4
Space 1 with the projection's input and output recorded at each of its four steps (FID of each,
FID of the input with only its 6D rotations replaced by the output's), with both IK modes, and
Phys-Err of the final motions split by projection outcome.

    python benchmarks/projection_fidelity.py --corpus CORPUS --num 64 --max-seconds 4 --generated

About a minute on 2 CPU cores (docs/physdiff.md has the tables).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.metrics import quality
from warp_physdiff.metrics.data import FeatureSet, load_corpus_features, load_normalization
from warp_physdiff.metrics.evaluation import ProtocolConfig, text_to_motion_scores
from warp_physdiff.metrics.evaluator import Evaluator
from warp_physdiff.metrics.physics import physics_metrics
from warp_physdiff.motion.humanml3d import FEATURE_SLICES, motion_to_features
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.physdiff import (DEFAULT_SOLE_OFFSET, PhysDiffConfig, PhysDiffSampler, features_to_ik_motions,
                                    motions_to_features)


def pick_clips(ref: FeatureSet, n: int, max_frames: int, rng: np.random.Generator) -> list[int]:
    """n test clips with captions, one per caption group first (so R-Precision batches form)."""
    by_group: dict[int, list[int]] = {}
    for i in range(len(ref)):
        if ref.captions[i]:
            by_group.setdefault(int(ref.groups[i]), []).append(i)
    firsts = [v[int(rng.integers(len(v)))] for v in by_group.values()]
    rng.shuffle(firsts)
    rest = [i for v in by_group.values() for i in v if i not in set(firsts)]
    rng.shuffle(rest)
    return (firsts + rest)[:n]


class Scorer:
    """FID / R-Precision / embedding shift of feature sets against the test split and an input set."""

    def __init__(self, ev: Evaluator, ref: FeatureSet, seed: int):
        self.ev, self.ref, self.seed = ev, ref, seed
        self.ref_emb = self.emb(ref.features)

    def emb(self, feats) -> np.ndarray:
        return self.ev.embed_motions([np.asarray(f, np.float32) for f in feats], None)

    def text(self, feats, caps) -> dict:
        fs = FeatureSet([np.asarray(f, np.float32) for f in feats], [[c] for c in caps], [""] * len(feats))
        return text_to_motion_scores(self.ev, self.ref, fs, np.random.default_rng(self.seed),
                                     ProtocolConfig(repeats=1, batch_size=32), with_multimodality=False)


def project(proj: PhysicsProjector, feats, keep: bool, residual: bool, sole: float):
    """Real features -> IK motions -> (simulated unless ``residual`` is None) -> features; returns
    the features, the motions (20 fps) and the projection's result (None without simulation)."""
    rows = [len(f) for f in feats]
    kin = features_to_ik_motions(feats, 20.0, proj.body.offsets, sole, extend=1, keep_rotations=keep)
    if residual is None:
        return motions_to_features(kin, rows), [m.slice(0, n) for m, n in zip(kin, rows)], None
    p = PhysicsProjector(proj.policy, proj.env_config, proj.body, proj.device,
                         dataclasses.replace(proj.config, residual=residual))
    res = p.project_with_info(kin)
    return motions_to_features(res.motions, rows), [m.slice(0, n) for m, n in zip(res.motions, rows)], res


def ankle_angle(feats) -> float:
    """Mean rotation angle [deg] of the two ankles' local rotations (the features' 6D slice)."""
    sl = FEATURE_SLICES["rot6d"]
    x = np.concatenate([np.asarray(f)[:, sl] for f in feats]).reshape(-1, 21, 6)[:, [6, 7]]  # L/R_Ankle = joints 7, 8
    R = rot.sixd_to_matrix(x)
    return float(np.degrees(np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1))).mean())


def failure_table(proj: PhysicsProjector, feats, sole: float) -> None:
    """How the humanoid stood one policy step before each failure of one projection of ``feats``:
    fallen (pelvis below 70% of the reference's height) or upright but left behind."""
    from warp_physdiff.imitation.tracking import SIM_FPS, track_clips
    from warp_physdiff.motion.ops import resample

    kin = [resample(m, SIM_FPS) for m in features_to_ik_motions(feats, 20.0, proj.body.offsets, sole, extend=1)]
    roll = track_clips(kin, proj.policy, proj.env_config, proj.body, proj.device)
    fallen = behind = 0
    dist = []
    for ref, sim, frames in zip(kin, roll.simulated, roll.failed_frames):
        for t in frames:
            a, b = sim.root_pos[t - 1], ref.root_pos[t - 1]
            dist.append(float(np.linalg.norm(a[:2] - b[:2])))
            if a[2] < 0.7 * b[2]:
                fallen += 1
            else:
                behind += 1
    n = fallen + behind
    print("### Generated motions, kinematic samples projected once (kept twist): the failures\n")
    if n == 0:
        print("no failure\n")
        return
    print(f"{n} failures in {sum(len(f) > 0 for f in roll.failed_frames)} of {len(kin)} motions; one step before "
          f"each: fallen (pelvis below 70% of the reference's height) {fallen}, upright {behind}; horizontal pelvis "
          f"distance to the reference median {1000 * np.median(dist):.0f} mm, max {1000 * max(dist):.0f} mm\n")


def fmt(x, d=2):
    return "-" if x is None or not np.isfinite(x) else f"{x:.{d}f}"


def window_features(corpus: str, clip_id: str, seconds: float) -> np.ndarray:
    """Features (rows, 263) of the first ``seconds`` of a corpus motion, canonicalised on that window
    (so that the floor and the smoothed heading are the window's, as a generated clip's are)."""
    m = Motion.load(Path(corpus) / "motions" / f"{clip_id}.npz")
    n = min(m.num_frames, int(round(seconds * m.fps)) + 1)
    return motion_to_features(m.slice(0, n))[0]


def real_section(args, sc: Scorer, proj: PhysicsProjector, ref: FeatureSet, std: np.ndarray):
    rng = np.random.default_rng(args.seed)
    max_frames = int(round(args.max_seconds * 20))
    idx = pick_clips(ref, args.num, max_frames, rng)
    caps = [ref.captions[i][int(rng.integers(len(ref.captions[i])))] for i in idx]
    feats = [window_features(args.corpus, ref.ids[i], args.max_seconds) for i in idx]
    in_emb = sc.emb(feats)
    print(f"## Real test motions through the projection ({len(idx)} clips, <= {args.max_seconds:g} s)\n")
    print("| | FID (test) | FID (vs input) | R-Prec top-1 | top-3 | tracked ok | tracked ok: root speed < 1 / >= 1 m/s | "
          "resets / motion | joint err [mm] | Phys-Err [mm] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    body = proj.body
    kin_in = features_to_ik_motions(feats, 20.0, body.offsets, args.sole_offset)
    fast = np.array([np.median(np.linalg.norm(np.diff(m.root_pos[:, :2], axis=0), axis=1)) * m.fps >= 1.0 for m in kin_in])
    q = sc.text(feats, caps)
    sk_in = physics_metrics(kin_in, body=body).skate
    skate_note = (f"real inputs: Skate {sk_in[~fast].mean():.1f} mm (root speed < 1 m/s) / "
                  f"{sk_in[fast].mean() if fast.any() else float('nan'):.1f} mm (>= 1 m/s)")
    print(f"| real (input) | {fmt(q['FID'])} | 0.00 | {fmt(q['R-Prec top-1'], 3)} | {fmt(q['R-Prec top-3'], 3)} | - | "
          f"({(~fast).sum()} / {fast.sum()} motions) | - | - | "
          f"{fmt(physics_metrics(kin_in, body=body).mean()['Phys-Err'], 1)} |")
    outs = {}
    for name, keep, residual in (("IK -> FK, heuristic twist", False, None), ("IK -> FK, kept twist", True, None),
                                 ("sim, heuristic twist", False, True), ("sim, kept twist", True, True),
                                 ("sim, kept twist, wrench off", True, False)):
        t = time.perf_counter()
        out, motions, res = project(proj, feats, keep, residual, args.sole_offset)
        secs = time.perf_counter() - t
        outs[name] = out
        q = sc.text(out, caps)
        pm = physics_metrics(motions, body=body).mean()
        ok = resets = err = None
        by_speed = "-"
        if res is not None:
            ok = float(res.success.mean())
            by_speed = (f"{res.success[~fast].mean() if (~fast).any() else float('nan'):.2f} / "
                        f"{res.success[fast].mean() if fast.any() else float('nan'):.2f}")
            resets = float(np.mean([len(f) for f in res.failed_frames]))
            err = 1000.0 * float(res.joint_error.mean())
        print(f"| {name} | {fmt(q['FID'])} | {fmt(quality.fid(in_emb, sc.emb(out)))} | {fmt(q['R-Prec top-1'], 3)} | "
              f"{fmt(q['R-Prec top-3'], 3)} | {fmt(ok)} | {by_speed} | {fmt(resets)} | {fmt(err, 1)} | {fmt(pm['Phys-Err'], 1)} |",
              flush=True)
        if args.verbose:
            print(f"  ({name}: {secs:.1f} s)")
    print(f"\n{skate_note}\n")
    for name in ("IK -> FK, heuristic twist", "sim, heuristic twist", "sim, kept twist"):
        group_table(f"Feature groups, real motions, {name}", sc, feats, outs[name], std)
    return idx


def group_table(title: str, sc: Scorer, inp, out, std: np.ndarray) -> None:
    """Per feature group: RMS change and bias [corpus std], and the embedding shift of swapping it."""
    e_in, e_out = sc.emb(inp), sc.emb(out)
    print(f"### {title}\n")
    print(f"all groups: shift {np.linalg.norm(e_in - e_out, axis=1).mean():.3f}, FID(input, output) "
          f"{quality.fid(e_in, e_out):.2f}\n")
    print("| group | RMS change [std] | bias [std] | input + this group projected: shift | FID | "
          "projected + this group of the input: shift | FID |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for g, sl in FEATURE_SLICES.items():
        d = np.concatenate([(b - a)[:, sl] for a, b in zip(inp, out)]) / std[sl]
        h1, h2 = [], []
        for a, b in zip(inp, out):
            x = np.array(a, dtype=np.float64)
            x[:, sl] = b[:, sl]
            h1.append(x)
            y = np.array(b, dtype=np.float64)
            y[:, sl] = a[:, sl]
            h2.append(y)
        e1, e2 = sc.emb(h1), sc.emb(h2)
        print(f"| {g} | {np.sqrt((d ** 2).mean()):.3f} | {d.mean():+.3f} | {np.linalg.norm(e1 - e_in, axis=1).mean():.3f} | "
              f"{quality.fid(e_in, e1):.2f} | {np.linalg.norm(e2 - e_in, axis=1).mean():.3f} | {quality.fid(e_in, e2):.2f} |")
    print()


def generated_section(args, sc: Scorer, proj: PhysicsProjector, ref: FeatureSet, std: np.ndarray) -> None:
    from warp_physdiff.diffusion.pipeline import MotionGenerator

    rng = np.random.default_rng(args.seed + 1)
    frames_max = int(round(args.gen_seconds * 20))
    idx = pick_clips(ref, args.num_generated, frames_max, rng)
    caps = [ref.captions[i][int(rng.integers(len(ref.captions[i])))] for i in idx]
    frames = [int(min(len(ref.features[i]), frames_max)) for i in idx]
    gen = MotionGenerator.from_checkpoint(args.weights or None, device="cpu")
    sl6 = FEATURE_SLICES["rot6d"]
    print(f"## Generated motions ({len(idx)} test captions, <= {args.gen_seconds:g} s, 50 steps, seed {args.seed})\n")
    print(f"mean ankle angle of the test split's features: {ankle_angle(ref.features):.1f} deg\n")
    summary = []
    for keep in (False, True):
        mode = "kept twist" if keep else "heuristic twist"
        sampler = PhysDiffSampler(gen, proj, PhysDiffConfig(progress=False, keep_rotations=keep,
                                                            sole_offset=args.sole_offset))
        log = []
        inner = sampler.project_features

        def recording(features, _inner=inner, _log=log):
            motions, new, ok, failed = _inner(features)
            _log.append(([np.asarray(f.detach().cpu().numpy() if hasattr(f, "detach") else f, np.float64)
                          for f in features], new, ok))
            return motions, new, ok, failed

        sampler.project_features = recording
        fast = None
        for sched in ("none", "post1", "end4"):
            log.clear()
            r = sampler.sample(texts=caps, seconds=[f / 20 for f in frames], seed=args.seed, schedule=sched)
            if sched == "none":
                kinematic = r.features
                # median horizontal root speed of each kinematic sample [m/s]: runs and jogs vs the rest
                speed = np.array([np.median(np.linalg.norm(np.diff(m.root_pos[:, :2], axis=0), axis=1)) * m.fps
                                  for m in r.motions])
                fast = speed >= 1.0
                if not keep:
                    sk = r.metrics.skate
                    print(f"kinematic samples: Skate {sk[~fast].mean():.1f} mm (root speed < 1 m/s, {(~fast).sum()}) / "
                          f"{sk[fast].mean() if fast.any() else float('nan'):.1f} mm (>= 1 m/s, {fast.sum()})\n")
            q = sc.text(r.features, caps)
            pm = r.metrics
            ok = r.final_success if r.final_success is not None else np.ones(len(caps), bool)
            split = by_speed = ""
            if r.final_success is not None:
                split = (f"{pm.phys_err[ok].mean():.1f} ({ok.sum()}) / " if ok.any() else "- / ") + \
                        (f"{pm.phys_err[~ok].mean():.1f} ({(~ok).sum()})" if (~ok).any() else "-")
                by_speed = (f"{ok[~fast].mean() if (~fast).any() else float('nan'):.2f} ({(~fast).sum()}) / "
                            f"{ok[fast].mean() if fast.any() else float('nan'):.2f} ({fast.sum()})")
            summary.append((mode, sched, q["FID"], q["R-Prec top-3"], pm.mean()["Phys-Err"],
                            None if r.final_success is None else float(ok.mean()), split, by_speed))
            if sched == "end4":
                print(f"### End 4 Space 1, {mode}: the four projections\n")
                print("| projection (step) | tracked ok | FID of its input | FID of its output | FID input + output's rot6d | "
                      "rot6d RMS change [std] | root height bias [std] | mean ankle angle in / out [deg] |")
                print("|---|---:|---:|---:|---:|---:|---:|---:|")
                for k, (fin, new, okk) in enumerate(log):
                    hyb = []
                    for a, b in zip(fin, new):
                        x = a.copy()
                        x[:, sl6] = b[:, sl6]
                        hyb.append(x)
                    d6 = np.concatenate([(b - a)[:, sl6] for a, b in zip(fin, new)]) / std[sl6]
                    dh = np.concatenate([(b - a)[:, 3] for a, b in zip(fin, new)]) / std[3]
                    print(f"| {k + 1} ({46 + k}) | {okk.mean():.2f} | {quality.fid(sc.ref_emb, sc.emb(fin)):.2f} | "
                          f"{quality.fid(sc.ref_emb, sc.emb(new)):.2f} | {quality.fid(sc.ref_emb, sc.emb(hyb)):.2f} | "
                          f"{np.sqrt((d6 ** 2).mean()):.3f} | {dh.mean():+.3f} | "
                          f"{ankle_angle(fin):.1f} / {ankle_angle(new):.1f} |")
                print()
                fin, new, _ = log[-1]
                group_table(f"Feature groups, generated, End 4 {mode}: the final projection", sc, fin, new, std)
    failure_table(proj, kinematic, args.sole_offset)
    print("### Generated motions: summary\n")
    print("| IK | schedule | FID | R-Prec top-3 | Phys-Err [mm] | tracked ok | Phys-Err ok / failed (count) | "
          "tracked ok: root speed < 1 / >= 1 m/s (count) |")
    print("|---|---|---:|---:|---:|---:|---|---|")
    for mode, sched, f, r3, pe, ok, split, by_speed in summary:
        print(f"| {mode} | {sched} | {fmt(f)} | {fmt(r3, 3)} | {fmt(pe, 1)} | {fmt(ok)} | {split or '-'} | {by_speed or '-'} |")
    print()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder with features/")
    p.add_argument("--num", type=int, default=64, help="real test clips")
    p.add_argument("--max-seconds", type=float, default=4.0, help="cap on the real clips' length [s]")
    p.add_argument("--generated", action="store_true", help="also the denoiser's samples (kinematic, post1, End 4)")
    p.add_argument("--num-generated", type=int, default=32, help="generated samples (test captions)")
    p.add_argument("--gen-seconds", type=float, default=2.0, help="cap on the generated motions' length [s]")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--evaluator", default="", help="evaluator folder (default: the shipped one)")
    p.add_argument("--sole-offset", type=float, default=DEFAULT_SOLE_OFFSET, help="sole offset [m]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--verbose", action="store_true", help="print the time of each row")
    args = p.parse_args()
    if args.num < 32 or (args.generated and args.num_generated < 32):
        p.error("--num and --num-generated: expected at least 32 (one R-Precision batch)")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t0 = time.perf_counter()
    ev = Evaluator.load(args.evaluator or None)
    ref = load_corpus_features(args.corpus, "test")
    _, std = load_normalization(args.corpus)
    proj = PhysicsProjector(args.policy or SHIPPED_POLICY, device="cpu", config=ProjectorConfig(batch_size=1024))
    sc = Scorer(ev, ref, args.seed)
    print(f"policy epoch {proj.policy_info.get('epoch', '?')}; evaluator: {args.evaluator or 'shipped'}; "
          f"test split {len(ref)} clips; seed {args.seed}\n")
    real_section(args, sc, proj, ref, np.asarray(std, np.float64))
    if args.generated:
        generated_section(args, sc, proj, ref, np.asarray(std, np.float64))
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
