"""What the imitation policy's residual root force does, in ground contact and airborne: a markdown table.

Tracks every clip of a corpus split with each ``--policy`` (as ``warp-physdiff eval-imitation``
does: one env per clip, residual wrench on) and splits the policy steps of the Bandai-Namco clips
by the simulated body's state at the step's end: *in contact* when the lowest point of its
collision geometry is at most ``--contact-height`` above the ground, *airborne* otherwise. Per
state it prints the mean vertical residual force ``F_z`` (world Z up; positive lifts the body,
negative presses it onto the ground, adding to its weight) and the mean horizontal magnitude
``|F_xy|`` [N], with ``F_z`` as a fraction of the body's weight. A residual force that presses a
standing body down buys friction the feet would not have (less foot skate at no joint effort);
one that lifts an airborne body lets it hang (Float outside flight phases).

    python benchmarks/residual_wrench_use.py --corpus CORPUS --policy training/imitation-slip/networks/epoch_000749 \\
        warp_physdiff/assets/imitation
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation.evaluation import ImitationEvalConfig, corpus_clips, imitate, load_policy
from warp_physdiff.metrics.physics import GRAVITY, body_lowest_points, physics_metrics
from warp_physdiff.motion.motion import load_motions


def wrench_by_contact(lowest: np.ndarray, wrench: np.ndarray, contact_height: float) -> dict[str, np.ndarray]:
    """Residual forces of one clip's policy steps, split by contact state.

    Args:
        lowest: (T,) height of the simulated body's lowest point at each frame [m], Z up.
        wrench: (T, 6) root wrench applied over the step ending at each frame [N, N m] (row 0,
            the start, has no step and is left out).
        contact_height: a frame is in contact when ``lowest`` is at most this [m].

    Returns:
        ``contact_fz``, ``air_fz`` (vertical force [N] of the steps in each state) and
        ``contact_fxy``, ``air_fxy`` (horizontal force magnitudes [N]).
    """
    lowest, wrench = np.asarray(lowest, np.float64), np.asarray(wrench, np.float64)
    if lowest.ndim != 1 or wrench.shape != (len(lowest), 6):
        raise ValueError(f"lowest, wrench: expected shapes (T,) and (T, 6), got {lowest.shape} and {wrench.shape}")
    if not (np.isfinite(contact_height) and contact_height >= 0):
        raise ValueError(f"contact_height: expected a number >= 0 of metres, got {contact_height!r}")
    touch = lowest[1:] <= contact_height
    fz, fxy = wrench[1:, 2], np.linalg.norm(wrench[1:, :2], axis=1)
    return {"contact_fz": fz[touch], "air_fz": fz[~touch], "contact_fxy": fxy[touch], "air_fxy": fxy[~touch]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder (prepare-data)")
    p.add_argument("--split", default="test", choices=("train", "val", "test"))
    p.add_argument("--policy", nargs="+", default=["warp_physdiff/assets/imitation"], help="policy folders")
    p.add_argument("--contact-height", type=float, default=0.02, help="contact threshold [m] (the metrics' default)")
    p.add_argument("--down-force-limit", type=float, default=None, metavar="N",
                   help="track with ImitationEnvConfig.wrench_down_force_limit set to N [N] (a what-if for "
                        "policies trained without the bound)")
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    if args.down_force_limit is not None and not args.down_force_limit >= 0:
        p.error("--down-force-limit: expected a non-negative force [N]")
    body = default_body()
    weight = float(body.total_mass) * GRAVITY
    clips = [c for c in corpus_clips(args.corpus, args.split) if c["source"] != "deepmimic"]
    motions = [load_motions(Path(args.corpus) / c["motion"])[0] for c in clips]
    print(f"{args.split} split, {len(clips)} Bandai-Namco clips, residual wrench on; body weight {weight:.0f} N; "
          f"contact: lowest point <= {args.contact_height * 1000:g} mm; downward force bound "
          f"{'as trained' if args.down_force_limit is None else f'{args.down_force_limit:g} N'}\n")
    print("| policy (epoch) | steps in contact | F_z in contact [N] | of weight | \\|F_xy\\| in contact [N] | "
          "steps airborne | F_z airborne [N] | \\|F_xy\\| airborne [N] | success | sim Skate [mm] | "
          "sim Phys-Err [mm] | seconds |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for pol in args.policy:
        model, env_config, info = load_policy(pol)
        if args.down_force_limit is not None:
            env_config = dataclasses.replace(env_config, wrench_down_force_limit=args.down_force_limit)
        t0 = time.perf_counter()
        res = imitate(motions, model, args.device, ImitationEvalConfig(), env_config, body)
        parts = [wrench_by_contact(body_lowest_points(m.joints, m.global_quat, body).min(-1), w, args.contact_height)
                 for m, w in zip(res.simulated, res.residual_wrench)]
        cat = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
        pm = physics_metrics(res.simulated, body).mean()

        def mean(k):
            return float(np.mean(cat[k])) if len(cat[k]) else float("nan")

        print(f"| {pol} ({info.get('epoch')}) | {len(cat['contact_fz'])} | {mean('contact_fz'):+.0f} | "
              f"{mean('contact_fz') / weight:+.0%} | {mean('contact_fxy'):.0f} | {len(cat['air_fz'])} | "
              f"{mean('air_fz'):+.0f} | {mean('air_fxy'):.0f} | {np.mean(res.success):.1%} | {pm['Skate']:.1f} | "
              f"{pm['Phys-Err']:.1f} | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
