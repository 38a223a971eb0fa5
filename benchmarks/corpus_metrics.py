"""Physics metrics of a prepared corpus's own motions: the "real motion" row of every table.

Usage:
    python benchmarks/corpus_metrics.py --corpus DIR [--split test] [--limit N] [--ground-by-clip SOURCE]

Reads DIR/index.json and DIR/motions/<id>.npz (written by `warp-physdiff prepare-data`),
computes Penetrate, Float, Skate and Phys-Err [mm] at 20 fps on the default humanoid's
collision geometry (rules in docs/metrics.md), and prints markdown tables: by split, by source,
and the whole corpus. Mirrored clips are included (they are motions of the corpus too).

``--ground-by-clip SOURCE`` adds, for the unmirrored clips of the sources whose names start with
SOURCE (``deepmimic``, ``bandai``), where their ground came from: retargeting shifts a clip
vertically so that the 10th percentile over frames of its lowest collision point is at z = 0
(``RetargetConfig.ground_percentile``). It counts the clips by the body group (feet, hands,
other) lowest in most of the frames at or below that percentile and, for at most 50 clips, gives
a table of each clip's group, the median height of its lowest foot and hand points and its
metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from warp_physdiff.body import skeleton
from warp_physdiff.body.geometry import default_geoms
from warp_physdiff.metrics.physics import PhysicsMetrics, PhysicsMetricsConfig, physics_metrics
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion.retarget import RetargetConfig, lowest_point

_N = {n: i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES)}
GROUND_GROUPS = {"feet": ("L_Ankle", "L_Foot", "R_Ankle", "R_Foot"),
                 "hands": ("L_Wrist", "L_Hand", "R_Wrist", "R_Hand")}
"""Body groups of the ground diagnostic (every other body is "other")."""


def ground_sources(motion: Motion, percentile: float = RetargetConfig.ground_percentile) -> dict:
    """Where a clip's ground came from: per body group (feet, hands, other) the per-frame lowest
    collision point [m] (T,); the group lowest in most frames at or below the clip's
    ``percentile`` of the overall lowest point; the median lowest feet and hand heights [m]."""
    geoms = default_geoms()
    groups = {g: [x for x in geoms if skeleton.SMPL_JOINT_NAMES[x.body] in names] for g, names in GROUND_GROUPS.items()}
    named = {x.body for gs in groups.values() for x in gs}
    groups["other"] = [x for x in geoms if x.body not in named]
    low = {g: lowest_point(motion, gs) for g, gs in groups.items()}
    overall = np.min(np.stack(list(low.values())), 0)
    sel = overall <= np.percentile(overall, percentile)
    which = np.argmin(np.stack([low[g][sel] for g in low]), 0)
    names = list(low)
    setter = names[int(np.bincount(which, minlength=len(names)).argmax())]
    return {"setter": setter, "feet_median": float(np.median(low["feet"])), "hands_median": float(np.median(low["hands"]))}

COLUMNS = ("Penetrate", "Float", "Skate", "Phys-Err", "Float (all frames)", "Flight frames", "Contact pairs")


def table(rows: list[tuple[str, int, int, dict]]) -> str:
    head = "| group | clips | frames (20 fps) | " + " | ".join(COLUMNS) + " |"
    sep = "|---|---|---|" + "---|" * len(COLUMNS)
    lines = [head, sep]
    for name, n, frames, m in rows:
        cells = [f"{m[c]:.3f}" for c in COLUMNS]
        lines.append(f"| {name} | {n} | {frames} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", required=True, help="corpus folder with index.json")
    ap.add_argument("--split", default=None, help="only this split (train, val or test)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N clips (a quick look)")
    ap.add_argument("--no-flight-rule", action="store_true", help="count Float in flight phases too")
    ap.add_argument("--ground-by-clip", default=None, metavar="SOURCE",
                    help="ground diagnostic for the unmirrored clips of the sources starting with SOURCE (deepmimic, bandai)")
    args = ap.parse_args(argv)

    root = Path(args.corpus)
    index = json.loads((root / "index.json").read_text())
    clips = [c for c in index["clips"] if args.split is None or c["split"] == args.split][: args.limit]
    if not clips:
        print("no clips selected", file=sys.stderr)
        return 2
    cfg = PhysicsMetricsConfig(exclude_flight=not args.no_flight_rule)
    t0 = time.perf_counter()
    results: list[PhysicsMetrics] = []
    for c in tqdm(clips, desc="metrics"):
        results.append(physics_metrics(Motion.load(root / c["motion"]), config=cfg))
    allm = PhysicsMetrics.concatenate(results)
    dt = time.perf_counter() - t0

    def group(key):
        out = []
        for v in sorted({str(c[key]) for c in clips}):
            idx = [i for i, c in enumerate(clips) if str(c[key]) == v]
            sub = PhysicsMetrics.concatenate([results[i] for i in idx])
            out.append((f"{key}={v}", len(idx), int(sub.num_frames.sum()), sub.mean()))
        return out

    rows = group("split") + group("source") + [("all", len(clips), int(allm.num_frames.sum()), allm.mean())]
    print(f"corpus: {len(clips)} clips, {int(allm.num_frames.sum())} frames at {cfg.fps:g} fps; "
          f"metrics in mm (per-motion means; fractions for the last two columns); {dt:.1f} s")
    print(table(rows))
    worst = np.argsort(-allm.phys_err)[:5]
    print("\nlargest Phys-Err clips: " + ", ".join(f"{clips[i]['id']} ({allm.phys_err[i]:.1f})" for i in worst))
    if args.ground_by_clip:
        sel = [i for i, c in enumerate(clips) if c["source"].startswith(args.ground_by_clip) and not c.get("mirrored")]
        if not sel:
            print(f"--ground-by-clip: no unmirrored clips of source {args.ground_by_clip!r} selected", file=sys.stderr)
            return 2
        ground = [ground_sources(Motion.load(root / clips[i]["motion"])) for i in sel]
        setters = {k: sum(g["setter"] == k for g in ground) for k in ("feet", "hands", "other")}
        high = sum(g["feet_median"] > 0.03 for g in ground)
        print(f"\n{args.ground_by_clip}: {len(sel)} unmirrored clips; ground set by the feet in {setters['feet']}, "
              f"the hands in {setters['hands']}, other bodies in {setters['other']}; median lowest foot point above "
              f"30 mm in {high}")
        if len(sel) > 50:
            print("(the per-clip table is printed for at most 50 clips)")
            return 0
        print("\nwhere each clip's ground came from (heights in mm)\n")
        print("| clip | split | ground set by | lowest foot point, median | lowest hand point, median | Penetrate | Float | Skate | Phys-Err |")
        print("|---|---|---|---:|---:|---:|---:|---:|---:|")
        for i, g in zip(sel, ground):
            m = results[i]
            print(f"| {clips[i]['id']} | {clips[i]['split']} | {g['setter']} | {1000 * g['feet_median']:.0f} | "
                  f"{1000 * g['hands_median']:.0f} | {m.penetrate[0]:.1f} | {m.floating[0]:.1f} | {m.skate[0]:.1f} | "
                  f"{m.phys_err[0]:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
