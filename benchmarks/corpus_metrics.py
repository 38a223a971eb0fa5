"""Physics metrics of a prepared corpus's own motions: the "real motion" row of every table.

Usage:
    python benchmarks/corpus_metrics.py --corpus DIR [--split test] [--limit N]

Reads DIR/index.json and DIR/motions/<id>.npz (written by `warp-physdiff prepare-data`),
computes Penetrate, Float, Skate and Phys-Err [mm] at 20 fps on the default humanoid's
collision geometry (rules in docs/metrics.md), and prints markdown tables: by split, by source,
and the whole corpus. Mirrored clips are included (they are motions of the corpus too).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from warp_physdiff.metrics.physics import PhysicsMetrics, PhysicsMetricsConfig, physics_metrics
from warp_physdiff.motion.motion import Motion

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
    return 0


if __name__ == "__main__":
    sys.exit(main())
