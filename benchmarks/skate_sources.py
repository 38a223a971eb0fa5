"""Where the projection's foot skate comes from: sliding, rolling, chatter or the 30 -> 20 fps resampling.

Kinematic motions (default: the shipped denoiser's samples, ``schedule="none"``, of a few
walking / jogging / turning prompts, 3 s each, seeded; with ``--corpus`` also real test-split
clips) are projected once with the shipped policy, the way :meth:`PhysDiffSampler.project_features`
does it: features -> IK motion (20 fps, one frame appended) -> resampled to 30 fps -> simulated
-> resampled back to 20 fps. The simulated motion at 30 fps (the simulator's states at every
control step: the output before its resampling) and after the resampling are split by
:func:`warp_physdiff.metrics.skate_sources.skate_sources` into the touching Skate's sliding,
rolling, chatter and hover parts, with the share of frames in contact (a contact point of the body in
the ground) and the contact points' mean slip speed; the kinematic inputs the same way with
geometric contact (a contact point at most 5 mm high); with ``--residual-off``, as a diagnostic,
the projection without the policy's residual root wrench too (``ProjectorConfig(residual=False)``,
not PhysDiff's projection). Markdown tables on stdout.

    python benchmarks/skate_sources.py                        # 32 sampled motions, under a minute on 2 CPU cores
    python benchmarks/skate_sources.py --corpus CORPUS --num-real 16 --residual-off
    python benchmarks/skate_sources.py --fixed-speed 0.01   # "stays put" at the friction's 1 cm/s
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from warp_physdiff.imitation.export import SHIPPED_POLICY
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.imitation.tracking import track_clips
from warp_physdiff.metrics.physics import PhysicsMetricsConfig, physics_metrics
from warp_physdiff.metrics.skate_sources import SkateSources, SkateSourcesConfig, skate_sources
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion.ops import resample_batch
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler, features_to_ik_motions

PROMPTS = [
    "a person walks forward",
    "a person walks forward and turns left",
    "a person jogs forward",
    "a person walks in a circle",
    "a person turns around and walks back",
    "a person walks slowly forward",
    "a person runs forward",
    "a person walks forward and turns right",
]
FOOT_NAMES = ("L_Ankle", "L_Foot (toe)", "R_Ankle", "R_Foot (toe)")
SIM = SkateSourcesConfig()
"""simulated motions: a contact point is in contact while it penetrates (the simulator's rule)"""
GEOM = SkateSourcesConfig(point_contact_height=0.005)
"""kinematic motions: geometric contact, a contact point at most 5 mm high"""


def split_table(rows: list[tuple[str, SkateSources]]) -> str:
    """Per foot body and in total: contact share, slip speed, touching Skate and its split [mm]."""
    out = ["| motions | fps | foot body | in contact | slip speed [m/s] | points slipping | bounces/s | touching Skate | sliding | rolling | chatter | hover |",
           "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, s in rows:
        slip, fast, bnc = s.mean_slip_speed(), s.slipping_share(), s.bounce_rate()
        for f in range(4):
            out.append(f"| {name} | {s.fps:g} | {FOOT_NAMES[f]} | {s.contact_share[:, f].mean():.2f} | {slip[f]:.3f} | {fast[f]:.2f} | {bnc[f]:.2f} | "
                       f"{s.touching[:, f].mean():.2f} | {s.sliding[:, f].mean():.2f} | {s.rolling[:, f].mean():.2f} | "
                       f"{s.chatter[:, f].mean():.2f} | {s.hover[:, f].mean():.2f} |")
        c = s.slip_count.sum()
        tot_slip = s.slip_sum.sum() / c if c else float("nan")
        tot_fast = s.slip_fast.sum() / c if c else float("nan")
        tot = {k: getattr(s, k).sum(1).mean() for k in ("touching", "sliding", "rolling", "chatter", "hover")}
        out.append(f"| {name} | {s.fps:g} | **all** | {s.contact_share.mean():.2f} | {tot_slip:.3f} | {tot_fast:.2f} | {s.bounce_rate().sum():.2f} | "
                   f"**{tot['touching']:.2f}** | {tot['sliding']:.2f} | {tot['rolling']:.2f} | {tot['chatter']:.2f} | {tot['hover']:.2f} |")
    return "\n".join(out)


def rate_row(name: str, m30: list[Motion], m20: list[Motion], body) -> str:
    """The metric's Skate and touching Skate at 30 fps, at 30 fps per 1/20 s, and at 20 fps."""
    a = physics_metrics(m30, body=body, config=PhysicsMetricsConfig(fps=30.0)).mean()
    b = physics_metrics(m20, body=body).mean()
    k = 30.0 / 20.0  # a constant speed moves the joints 1.5x as far per 20 fps frame pair
    return (f"| {name} | {a['Skate']:.2f} | {a['Skate (feet touching)']:.2f} | {k * a['Skate']:.2f} | "
            f"{k * a['Skate (feet touching)']:.2f} | {b['Skate']:.2f} | {b['Skate (feet touching)']:.2f} |")


def wrench_row(name: str, wrench: list[np.ndarray], sim30: SkateSources, force_limit: float) -> str:
    """Mean residual force and torque over the steps, the share of steps with a horizontal force
    component at its limit, and the correlation over motions of the mean horizontal force with
    the sliding and touching Skate at 30 fps."""
    w = [x[1:] for x in wrench]  # row 0 is the start
    fh = np.array([np.linalg.norm(x[:, :2], axis=-1).mean() for x in w])
    fz = np.mean([x[:, 2].mean() for x in w])
    sat = np.mean(np.concatenate([np.abs(x[:, :2]).max(-1) >= 0.99 * force_limit for x in w]))
    tq = np.mean([np.linalg.norm(x[:, 3:], axis=-1).mean() for x in w])

    def r(y):
        return float(np.corrcoef(fh, y)[0, 1]) if len(fh) > 2 and np.std(y) > 0 else float("nan")

    return (f"| {name} | {fh.mean():.1f} | {fz:.1f} | {sat:.3f} | {tq:.1f} | {r(sim30.sliding.sum(1)):.2f} | "
            f"{r(sim30.touching.sum(1)):.2f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default="", help="corpus folder with features/: real test-split clips too")
    p.add_argument("--num-real", type=int, default=8, help="real test clips (with --corpus)")
    p.add_argument("--seconds", type=float, default=3.0, help="length of the sampled and real motions [s]")
    p.add_argument("--seeds", type=int, default=4, help="samples per prompt (noise seeds seed, seed+1, ...)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--fixed-speed", type=float, default=SIM.fixed_speed,
                   help="a contact point slower than this stays put (rolling) [m/s]")
    p.add_argument("--residual-off", action="store_true",
                   help="also project without the policy's residual root wrench (a diagnostic; the humanoid then "
                        "fails and is reset, which moves the feet too)")
    args = p.parse_args()
    if args.seconds <= 0 or args.seeds < 1 or args.num_real < 1:
        p.error("--seconds, --seeds and --num-real: expected positive values")
    torch.manual_seed(args.seed)
    sim_cfg = SkateSourcesConfig(fixed_speed=args.fixed_speed)
    geom_cfg = SkateSourcesConfig(point_contact_height=GEOM.point_contact_height, fixed_speed=args.fixed_speed)
    proj = PhysicsProjector(args.policy or SHIPPED_POLICY, device="cpu", config=ProjectorConfig())
    proj_nw = PhysicsProjector(args.policy or SHIPPED_POLICY, device="cpu", config=ProjectorConfig(residual=False)) \
        if args.residual_off else None
    sampler = PhysDiffSampler.from_pretrained(args.weights or None, device="cpu", config=PhysDiffConfig(progress=False))
    body, fps20 = proj.body, sampler.fps
    cfg = sampler.config

    groups: list[tuple[str, list[np.ndarray]]] = []
    t0 = time.perf_counter()
    feats = []
    for s in range(args.seeds):
        feats += sampler.sample(texts=PROMPTS, seconds=args.seconds, seed=args.seed + s, schedule="none").features
    groups.append(("sampled", feats))
    t_sample = time.perf_counter() - t0
    if args.corpus:
        from warp_physdiff.metrics.data import load_corpus_features

        ref = load_corpus_features(args.corpus, "test")
        rng = np.random.default_rng(args.seed)
        n_max = int(round(args.seconds * fps20))
        idx = rng.permutation(len(ref.features))[:args.num_real]
        rf = [np.asarray(ref.features[i][:n_max], np.float64) for i in idx]
        groups.append(("real test", rf))

    print(f"policy epoch {proj.policy_info.get('epoch', '?')}; {len(PROMPTS)} prompts x {args.seeds} seed(s), "
          f"{args.seconds:g} s; sampling {t_sample:.0f} s on CPU; fixed speed {args.fixed_speed:g} m/s\n")
    splits, rates, wrenches = [], [], []
    for name, fs in groups:
        rows = [len(f) for f in fs]
        # the projection's own path (PhysDiffSampler.project_features, PhysicsProjector)
        kin20 = features_to_ik_motions(fs, fps20, body.offsets, cfg.sole_offset, cfg.ik, extend=1,
                                       keep_rotations=cfg.keep_rotations)
        kin30 = resample_batch(kin20, 30.0)
        kin20_rows = [m.slice(0, n) for m, n in zip(kin20, rows)]  # what the metrics see of a kinematic sample
        t = time.perf_counter()
        # the projector's own tracking loop on CPU (PhysicsProjector._rollout), for its root wrenches
        roll = track_clips(kin30, proj.policy, proj.env_config, body, "cpu", proj.config.deterministic,
                           proj.config.seed, proj.config.residual)
        t_proj = time.perf_counter() - t
        sim30 = roll.simulated
        ok = np.array([len(f) == 0 for f in roll.failed_frames])
        sim20 = [m.slice(0, n) for m, n in zip(resample_batch(sim30, fps20, [m.num_frames for m in kin20]), rows)]
        print(f"{name}: {len(fs)} motions projected in {t_proj:.1f} s on CPU; "
              f"{int(ok.sum())}/{len(fs)} without a reset")
        if args.residual_off:
            # a diagnostic: the same projection without the policy's residual root wrench
            res_nw = proj_nw.project_with_info(kin30)
            sim30_nw = res_nw.motions
            sim20_nw = [m.slice(0, n) for m, n in zip(resample_batch(sim30_nw, fps20, [m.num_frames for m in kin20]), rows)]
            print(f"{name}, no residual wrench: {int(res_nw.success.sum())}/{len(fs)} without a reset")
        splits += [(f"{name}, kinematic", skate_sources(kin30, body=body, config=geom_cfg)),
                   (f"{name}, kinematic", skate_sources(kin20_rows, body=body, config=geom_cfg)),
                   (f"{name}, projected", skate_sources(sim30, body=body, config=sim_cfg)),
                   (f"{name}, projected", skate_sources(sim20, body=body, config=sim_cfg)),
                   (f"{name}, projected (geometric contact)", skate_sources(sim30, body=body, config=geom_cfg))]
        wrenches.append(wrench_row(name, roll.residual_wrench, splits[-3][1], proj.env_config.wrench_force_limit))
        rates += [rate_row(f"{name}, kinematic", kin30, kin20_rows, body), rate_row(f"{name}, projected", sim30, sim20, body)]
        if args.residual_off:
            splits.append((f"{name}, projected, no residual wrench", skate_sources(sim30_nw, body=body, config=sim_cfg)))
            rates.append(rate_row(f"{name}, projected, no residual wrench", sim30_nw, sim20_nw, body))
    print("\n### The touching Skate split [mm per frame pair]\n")
    print(split_table(splits))
    print("\n### Skate at the simulator's 30 fps and after resampling to 20 fps [mm per frame pair]\n")
    print("| motions | Skate @30 | touching @30 | Skate @30 x1.5 | touching @30 x1.5 | Skate @20 | touching @20 |\n"
          "|---|---:|---:|---:|---:|---:|---:|")
    print("\n".join(rates))
    print("\n### The policy's residual root wrench during the projection (30 Hz steps)\n")
    print("| motions | mean horizontal force [N] | mean vertical force [N] | steps with a horizontal component at the limit | "
          "mean torque [N m] | r(horizontal force, sliding) | r(horizontal force, touching Skate) |\n"
          "|---|---:|---:|---:|---:|---:|---:|")
    print("\n".join(wrenches))


if __name__ == "__main__":
    main()
