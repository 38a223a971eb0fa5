"""How far motions leave the ground, and how far their pelvis departs from a free fall while airborne.

For generated motions (the shipped denoiser or ``--weights``, kinematic only, through the
projection's IK) of each ``--prompts`` text, and for captured clips of a corpus (``--corpus C
--clips NAME ...``), all at 20 fps, prints a markdown table per source:

* **lift**: the highest lowest point of the body's collision geometry over the motion [mm];
* **pelvis off free fall**: over the airborne runs between two supported frames (lowest point
  above ``--contact-height``, at least 3 frames), the largest ``|a_z + g|`` of the pelvis's
  vertical acceleration (second differences) [m/s^2]. A body in flight moves its centre of mass
  at ``a_z = -g``; the pelvis departs from that by what the limbs do (flips, tucks), so captured
  acrobatics show tens of m/s^2 here too: compare with them, not with 0.
* Float and Phys-Err of the motions [mm] (``warp_physdiff.metrics.physics``).

Rows give the median over a prompt's ``--num`` samples and how many exceed ``--lift-mm`` and
``--accel``.

    python benchmarks/flight_check.py --prompts "a man dances and spins" "someone spins around" \\
        --num 16 --corpus CORPUS --clips deepmimic_spin deepmimic_spinkick deepmimic_sideflip
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from warp_physdiff.body.spec import BodySpec, default_body
from warp_physdiff.metrics.physics import body_lowest_points, physics_metrics
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion.ops import resample

GRAVITY = 9.81


def lowest_per_frame(motion: Motion, body: BodySpec) -> np.ndarray:
    """(T,) height of the lowest collision-geometry point per frame [m], world frame, Z up."""
    low = body_lowest_points(motion.joints[None], motion.global_quat[None], body)
    return np.asarray(low).reshape(motion.num_frames, -1).min(-1)


def flight_excess(lowest, pelvis_z, fps: float, contact_height: float = 0.02) -> float:
    """Largest ``|a_z + g|`` of the pelvis over the airborne runs of one motion [m/s^2].

    Args:
        lowest: (T,) lowest point per frame [m].
        pelvis_z: (T,) pelvis height per frame [m].
        fps: frame rate [Hz].
        contact_height: a frame is airborne when ``lowest`` is above this [m].

    Returns:
        0 when no airborne run of at least 3 frames lies between two supported frames (runs at
        the motion's ends are left out: their take-off or landing is not seen).
    """
    lowest = np.asarray(lowest, dtype=np.float64)
    z = np.asarray(pelvis_z, dtype=np.float64)
    if lowest.ndim != 1 or z.shape != lowest.shape:
        raise ValueError(f"lowest, pelvis_z: expected two (T,) arrays, got shapes {lowest.shape} and {z.shape}")
    if not fps > 0:
        raise ValueError(f"fps: expected a positive frame rate, got {fps!r}")
    air = np.concatenate([[0], (lowest > contact_height).astype(np.int8), [0]])
    d = np.diff(air)
    best = 0.0
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        if a == 0 or b == len(lowest) or b - a < 3:
            continue
        az = np.diff(z[a:b], 2) * fps * fps
        best = max(best, float(np.abs(az + GRAVITY).max()))
    return best


def flight_rows(motions: list[Motion], body: BodySpec, contact_height: float = 0.02) -> list[dict]:
    """Per motion (resampled to 20 fps): ``lift`` [m] and ``excess`` [m/s^2]."""
    out = []
    for m in motions:
        m20 = resample(m, 20.0)
        low = lowest_per_frame(m20, body)
        out.append({"lift": float(low.max()), "excess": flight_excess(low, m20.root_pos[:, 2], 20.0, contact_height)})
    return out


def summary(name: str, motions: list[Motion], body: BodySpec, lift_mm: float, accel: float,
            contact_height: float) -> str:
    rows = flight_rows(motions, body, contact_height)
    lift = np.array([r["lift"] for r in rows]) * 1000.0
    exc = np.array([r["excess"] for r in rows])
    pm = physics_metrics(motions, body=body).mean()
    n = len(rows)
    return (f"| {name} | {n} | {np.median(lift):.0f} | {int(np.sum(lift > lift_mm))}/{n} | {np.median(exc):.1f} | "
            f"{exc.max():.1f} | {int(np.sum(exc > accel))}/{n} | {pm['Float']:.1f} | {pm['Phys-Err']:.1f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--prompts", nargs="*", default=[], help="text prompts to sample")
    p.add_argument("--num", type=int, default=16, help="samples per prompt")
    p.add_argument("--seconds", type=float, default=3.0, help="length of each sample [s]")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--guidance-scale", type=float, default=None,
                   help="classifier-free guidance scale (default: the sampler's, 2.5)")
    p.add_argument("--corpus", default="", help="corpus folder (prepare-data) for --clips")
    p.add_argument("--clips", nargs="*", default=[], help="clip ids of --corpus (e.g. deepmimic_spin)")
    p.add_argument("--lift-mm", type=float, default=300.0, help="count motions lifting the body above this [mm]")
    p.add_argument("--accel", type=float, default=40.0, help="count motions whose pelvis departs from free fall by more [m/s^2]")
    p.add_argument("--contact-height", type=float, default=0.02, help="airborne above this [m]")
    a = p.parse_args(argv)
    if not a.prompts and not a.clips:
        p.error("--prompts, --clips: give at least one prompt or clip")
    if a.num < 1:
        p.error("--num: expected at least 1 sample per prompt")
    if not a.seconds > 0:
        p.error("--seconds: expected a positive length [s]")
    if a.clips and not a.corpus:
        p.error("--clips: needs --corpus")
    body = default_body()
    print("| motions | n | lift, median [mm] | lift > %g mm | pelvis off free fall, median [m/s^2] | max | > %g m/s^2 | "
          "Float [mm] | Phys-Err [mm] |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|" % (a.lift_mm, a.accel))
    t0 = time.perf_counter()
    if a.clips:
        from pathlib import Path

        for c in a.clips:
            f = Path(a.corpus) / "motions" / f"{c}.npz"
            if not f.is_file():
                p.error(f"--clips: {c!r} is not a clip of {a.corpus} (no {f})")
            print(summary(f"captured {c}", [Motion.load(f)], body, a.lift_mm, a.accel, a.contact_height))
    if a.prompts:
        from warp_physdiff.diffusion.pipeline import MotionGenerator
        from warp_physdiff.physdiff import DEFAULT_SOLE_OFFSET, features_to_ik_motions

        gen = MotionGenerator.from_checkpoint(a.weights or None, device="cpu")
        frames = int(min(gen.max_frames, round(a.seconds * gen.fps)))
        for prompt in a.prompts:
            if not prompt.strip():
                p.error("--prompts: expected non-empty text")
            kw = {} if a.guidance_scale is None else {"guidance_scale": a.guidance_scale}
            feats = gen.generate([frames] * a.num, texts=[prompt] * a.num, seed=a.seed, progress=False, **kw)
            motions = features_to_ik_motions(feats, gen.fps, body.offsets, DEFAULT_SOLE_OFFSET)
            print(summary(f"generated: {prompt}", motions, body, a.lift_mm, a.accel, a.contact_height))
    gs = "the sampler's" if a.guidance_scale is None else f"{a.guidance_scale:g}"
    print(f"\n{time.perf_counter() - t0:.0f} s; seed {a.seed}; guidance scale {gs}; contact height {a.contact_height} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
