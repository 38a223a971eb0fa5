"""Where a PhysDiff row's Phys-Err comes from, sample by sample: a markdown table.

Samples one row of ``physdiff_experiments.py`` (the same test conditions, drawn as that script
draws them when it runs the one experiment, and the same noise seed of repetition ``--repeat``)
and prints its ``--worst`` samples by Phys-Err with their condition, length, Penetrate / Float /
Skate, the fraction of frames in flight phases and whether the projection that gave the output
failed (the humanoid fell and was reset onto the reference), then the row's means and the share
of each metric that those samples carry. The means over the successful projections alone are a
diagnosis only: the row's figure counts every sample.

    python benchmarks/physdiff_worst_samples.py --corpus CORPUS --task text --schedule end4 --repeat 1
    # the captured test clips of the same conditions, projected once (the "Real motion, projected x1" row)
    python benchmarks/physdiff_worst_samples.py --corpus CORPUS --task text --schedule real_projected
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from warp_physdiff.diffusion.pipeline import MotionGenerator  # noqa: E402
from warp_physdiff.imitation.export import SHIPPED_POLICY  # noqa: E402
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig  # noqa: E402
from warp_physdiff.metrics.data import load_corpus_features  # noqa: E402
from warp_physdiff.metrics.evaluator import Evaluator  # noqa: E402
from warp_physdiff.metrics.physics import PhysicsMetrics  # noqa: E402
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler  # noqa: E402


def worst_rows(m: PhysicsMetrics, ok: np.ndarray, labels: list[str], frames: list[int], k: int) -> list[dict]:
    """The ``k`` motions of highest Phys-Err, highest first.

    Args:
        m: per-motion physics metrics of N motions [mm].
        ok: (N,) bool, the projection that gave each output did not fail.
        labels: N condition strings (captions or action names).
        frames: N motion lengths [frames at the sampler's rate].
        k: how many rows (at most N).

    Returns:
        dicts with ``index``, ``condition``, ``frames``, ``penetrate``, ``float``, ``skate``,
        ``phys_err`` [mm], ``flight`` (fraction of frames) and ``ok``.
    """
    n = len(m.phys_err)
    if not (len(ok) == len(labels) == len(frames) == n):
        raise ValueError(f"ok, labels, frames: expected {n} entries each (one per motion), "
                         f"got {len(ok)}, {len(labels)}, {len(frames)}")
    if k < 1:
        raise ValueError(f"k: expected at least 1 row, got {k}")
    order = np.argsort(-np.asarray(m.phys_err), kind="stable")[:k]
    return [{"index": int(i), "condition": labels[i], "frames": int(frames[i]), "penetrate": float(m.penetrate[i]),
             "float": float(m.floating[i]), "skate": float(m.skate[i]), "phys_err": float(m.phys_err[i]),
             "flight": float(m.flight_fraction[i]), "ok": bool(ok[i])} for i in order]


def shares(m: PhysicsMetrics, rows: list[dict]) -> dict[str, float]:
    """Per metric, the part of the row's mean [mm] that ``rows``' motions carry (each motion
    weighs 1/N in the mean)."""
    n = len(m.phys_err)
    idx = [r["index"] for r in rows]
    return {name: float(np.sum(np.asarray(arr)[idx]) / n) for name, arr in
            (("Penetrate", m.penetrate), ("Float", m.floating), ("Skate", m.skate), ("Phys-Err", m.phys_err))}


def mean_of_successes(m: PhysicsMetrics, ok: np.ndarray) -> dict[str, float]:
    """Means [mm] over the motions whose projection did not fail (NaN if none did)."""
    ok = np.asarray(ok, bool)
    if not ok.any():
        return {k: float("nan") for k in ("Penetrate", "Float", "Skate", "Phys-Err")}
    return {k: float(np.mean(np.asarray(a)[ok])) for k, a in
            (("Penetrate", m.penetrate), ("Float", m.floating), ("Skate", m.skate), ("Phys-Err", m.phys_err))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder with features/ (prepare-data)")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--task", default="text", choices=["text", "action"])
    p.add_argument("--schedule", default="end4",
                   help="the row's schedule (as `warp-physdiff sample --schedule`), or real_projected: the "
                        "conditions' captured test clips projected once")
    p.add_argument("--num", type=int, default=64, help="conditions (test clips)")
    p.add_argument("--max-seconds", type=float, default=3.0, help="cap on motion lengths [s]")
    p.add_argument("--batch", type=int, default=64, help="samples per sampler call")
    p.add_argument("--repeat", type=int, default=0, help="which repetition's noise seed (seed + 1000 repeat)")
    p.add_argument("--worst", type=int, default=10, help="rows of the table")
    p.add_argument("--down-force-limit", type=float, default=None, metavar="N",
                   help="project with the downward residual force bounded at N [N] "
                        "(ProjectorConfig.wrench_down_force_limit; default: as the policy was trained)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    if args.num < 1:
        p.error("--num: expected at least 1 condition")
    if args.repeat < 0:
        p.error("--repeat: expected a repetition index >= 0")
    if args.worst < 1:
        p.error("--worst: expected at least 1 row")
    if args.down_force_limit is not None and not args.down_force_limit >= 0:
        p.error("--down-force-limit: expected a non-negative force [N]")
    import physdiff_experiments as exp

    torch.manual_seed(args.seed)
    gen = MotionGenerator.from_checkpoint(args.weights or None, device=args.device)
    proj = PhysicsProjector(args.policy or SHIPPED_POLICY, device="cuda:0" if args.device == "cuda" else args.device,
                            config=ProjectorConfig(batch_size=1024, wrench_down_force_limit=args.down_force_limit))
    sampler = PhysDiffSampler(gen, proj, PhysDiffConfig(progress=False))
    ref = load_corpus_features(args.corpus, "test")
    rng = np.random.default_rng(args.seed)
    max_frames = int(min(gen.max_frames, round(args.max_seconds * gen.fps)))
    known = None
    if args.task == "action":
        classes = set(Evaluator.load(None).classes)
        known = [a for a in gen.bundle.actions if a in classes]
    idx, caps, contents, frames = exp.conditions(ref, args.num, max_frames, rng, known)
    texts, acts = (None, contents) if args.task == "action" else (caps, None)
    t0 = time.perf_counter()
    if args.schedule == "real_projected":  # the captured test clips, projected once (no diffusion)
        _, m, ok, _ = exp.real_projected_row(sampler, ref, idx, frames, args.batch)
    else:
        _, m, ok, _ = exp.sample_row(sampler, args.schedule, texts, acts, frames, args.batch,
                                     args.seed + 1000 * args.repeat)
    labels = list(contents) if args.task == "action" else list(caps)
    rows = worst_rows(m, ok, labels, frames, min(args.worst, len(frames)))
    print(f"{args.task}, schedule {args.schedule}, {len(frames)} conditions, <= {max_frames / gen.fps:g} s, "
          f"repetition {args.repeat} (seed {args.seed + 1000 * args.repeat}); policy epoch "
          f"{proj.policy_info.get('epoch', '?')}; downward residual force bound "
          f"{proj.env_config.wrench_down_force_limit if proj.env_config.wrench_down_force_limit is not None else 'as trained'}; "
          f"{time.perf_counter() - t0:.0f} s\n")
    print("| # | condition | frames | Penetrate | Float | Skate | Phys-Err | flight frames | projection ok |\n"
          "|---:|---|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['index']} | {r['condition'][:60]} | {r['frames']} | {r['penetrate']:.2f} | {r['float']:.2f} | "
              f"{r['skate']:.2f} | {r['phys_err']:.2f} | {r['flight']:.2f} | {'yes' if r['ok'] else 'FAILED'} |")
    mean, part, good = m.mean(), shares(m, rows), mean_of_successes(m, ok)
    print(f"\n| [mm] | Penetrate | Float | Skate | Phys-Err |\n|---|---:|---:|---:|---:|")
    print("| row mean, every sample | " + " | ".join(f"{mean[k]:.3f}" for k in ("Penetrate", "Float", "Skate", "Phys-Err")) + " |")
    print(f"| carried by the {len(rows)} above | " + " | ".join(f"{part[k]:.3f}" for k in ("Penetrate", "Float", "Skate", "Phys-Err")) + " |")
    print(f"| mean of the {int(np.sum(ok))} successful projections (diagnosis) | "
          + " | ".join(f"{good[k]:.3f}" for k in ("Penetrate", "Float", "Skate", "Phys-Err")) + " |")


if __name__ == "__main__":
    main()
