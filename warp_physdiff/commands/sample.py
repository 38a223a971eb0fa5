"""``warp-physdiff sample``: PhysDiff sampling from a text prompt or an action name."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("sample", help="generate physically plausible motions (PhysDiff)",
                       description="Sample --num-samples motions for one prompt with physics projection at the "
                                   "steps of --schedule (default end4 = End 4 Space 1), print each sample's "
                                   "physics metrics [mm] and projection outcome, and write USD / npz / GIF.")
    cond = p.add_mutually_exclusive_group(required=True)
    cond.add_argument("--text", help="text prompt")
    cond.add_argument("--action", help="action name (one of the denoiser's labels)")
    p.add_argument("--length", type=float, default=4.0, help="length of each motion [s]")
    p.add_argument("--num-samples", type=int, default=1, help="motions to sample for the prompt (one batch)")
    p.add_argument("--schedule", default="end4",
                   help="projection schedule: end4, end4space2, uniform4, start2end2, post1, post3, none, "
                        "or step indices steps:46,47,48,49 (0 = noisiest)")
    p.add_argument("--no-physics", action="store_true", help="kinematic sampling only (schedule none)")
    p.add_argument("--steps", type=int, default=50, help="sampling steps")
    p.add_argument("--guidance", type=float, default=2.5, help="classifier-free guidance scale")
    p.add_argument("--seed", type=int, default=0, help="seed of the diffusion noise")
    p.add_argument("--device", default="cpu", help="torch / simulator device (cpu, cuda)")
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--policy", default="", help="imitation policy folder (default: the shipped one)")
    p.add_argument("--wrench-down-force-limit", type=float, default=None, metavar="N",
                   help="project with the downward residual root force bounded at N newtons (0: none; "
                        "ProjectorConfig.wrench_down_force_limit; default: as the policy was trained)")
    p.add_argument("--out", default="", help="USD file to write (.usda/.usdc/.usd)")
    p.add_argument("--npz", default="", help="Motion batch .npz to write (joints (N, T, 24, 3), ...)")
    p.add_argument("--gif", default="", help="GIF to write (FILE_NN.gif per sample when several)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..physdiff import PhysDiffConfig, PhysDiffSampler, ProjectionSchedule, check_output_path, metrics_table, save_result
    from ..imitation.projector import ProjectorConfig

    from ..devices import check_torch_device

    # everything that can be checked without loading anything is checked first
    check_torch_device(args.device, "--device")
    if args.text is not None and not args.text.strip():
        raise ValueError("--text: empty prompt; describe the motion in words")
    if args.action is not None and not args.action.strip():
        raise ValueError("--action: empty action name")
    if not (np.isfinite(args.length) and args.length > 0):
        raise ValueError(f"--length: expected a length > 0 seconds, got {args.length}")
    if args.num_samples < 1:
        raise ValueError(f"--num-samples: expected a positive integer, got {args.num_samples}")
    down = args.wrench_down_force_limit
    if down is not None and not (np.isfinite(down) and down >= 0):
        raise ValueError(f"--wrench-down-force-limit: expected a force >= 0 newtons, got {down}")
    schedule = "none" if args.no_physics else args.schedule
    if args.steps < 1:
        raise ValueError(f"--steps: expected a positive integer, got {args.steps}")
    ProjectionSchedule.parse(schedule).hook_steps(args.steps)
    outs = {"usd": args.out and check_output_path(args.out, "usd", "--out"),
            "npz": args.npz and check_output_path(args.npz, "npz", "--npz"),
            "gif": args.gif and check_output_path(args.gif, "gif", "--gif")}
    cfg = PhysDiffConfig(schedule=schedule, num_inference_steps=args.steps, guidance_scale=args.guidance,
                         progress=not args.no_progress, projector=ProjectorConfig(wrench_down_force_limit=down))
    sampler = PhysDiffSampler.from_pretrained(args.weights or None, args.policy or None, device=args.device, config=cfg)
    n = args.num_samples
    texts = [args.text] * n if args.text is not None else None
    actions = [args.action] * n if args.action is not None else None
    sampler.check_request(texts, actions, args.length)
    res = sampler.sample(texts, actions, seconds=args.length, seed=args.seed)
    print(f"schedule {res.schedule.name}: projections at steps {res.hook_steps or '-'}"
          f"{f' + {res.schedule.post_repeats} after sampling' if res.schedule.post_repeats else ''}; "
          f"{res.timings['total']:.1f} s ({res.timings['projection']:.1f} s projecting)")
    print(metrics_table(res))
    written = save_result(res, outs["usd"] or None, outs["npz"] or None, outs["gif"] or None,
                          body=sampler._projector.body if sampler._projector is not None else None)
    for kind, paths in written.items():
        for p in paths:
            print(f"wrote {kind}: {p}")
    if res.final_success is not None and not res.final_success.all():
        print(f"warning: {int((~res.final_success).sum())} of {n} samples failed in the final projection "
              "(the humanoid fell and was reset onto the reference)")
    return 0
