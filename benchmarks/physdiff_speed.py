"""Sampling time of PhysDiff against kinematic sampling (the paper's inference-time comparison).

For each batch size and number of diffusion steps: seconds per call of kinematic sampling
(schedule none) and of PhysDiff (End 4 Space 1), and their ratio. Every call samples
``--seconds``-long motions from one action label; a first warm-up call (kernel loading, text
encoder) is not timed.

    python benchmarks/physdiff_speed.py --weights W.pt --quick            # CPU: batch 1, 16; 50 steps (+1000 at batch 1)
    python benchmarks/physdiff_speed.py --device cuda --batches 1,16,256 --steps 50,1000
"""

from __future__ import annotations

import argparse
import time

import torch

from warp_physdiff.diffusion.pipeline import MotionGenerator
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig
from warp_physdiff.physdiff import PhysDiffConfig, PhysDiffSampler


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", default="", help="denoiser .pt (default: the shipped weights)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--batches", default="1,16", help="batch sizes")
    p.add_argument("--steps", default="50,1000", help="diffusion step counts")
    p.add_argument("--seconds", type=float, default=4.0, help="motion length [s]")
    p.add_argument("--schedule", default="end4", help="PhysDiff's schedule")
    p.add_argument("--repeats", type=int, default=1, help="timed calls per cell (the mean is reported)")
    p.add_argument("--quick", action="store_true", help="batches 1,16 at 50 steps and batch 1 at 1000 steps")
    p.add_argument("--eager-projection", action="store_true",
                   help="launch the projection's kernels one by one (ProjectorConfig.cuda_graph=False; CUDA graphs are the default)")
    p.add_argument("--torch-observation", action="store_true",
                   help="the projection's observations with torch operators (ProjectorConfig.observation_kernel=False)")
    args = p.parse_args()
    gen = MotionGenerator.from_checkpoint(args.weights or None, device=args.device)
    proj = PhysicsProjector(device="cuda:0" if args.device == "cuda" else args.device,
                            config=ProjectorConfig(cuda_graph=not args.eager_projection,
                                                   observation_kernel=not args.torch_observation))
    action = gen.bundle.actions[0] if gen.model.config.num_actions else None
    text = None if action else "a person walks forward"
    cells = [(b, s) for s in map(int, args.steps.split(",")) for b in map(int, args.batches.split(","))]
    if args.quick:
        cells = [(1, 50), (16, 50), (1, 1000)]

    def run(batch, steps, schedule):
        s = PhysDiffSampler(gen, proj, PhysDiffConfig(schedule=schedule, num_inference_steps=steps, progress=False))
        if args.device == "cuda":
            torch.cuda.synchronize()
        t = time.perf_counter()
        for r in range(args.repeats):
            res = s.sample([text] * batch if text else None, [action] * batch if action else None,
                           seconds=args.seconds, seed=r)
        if args.device == "cuda":
            torch.cuda.synchronize()
        return (time.perf_counter() - t) / args.repeats, res

    run(1, 2, "end1")  # warm-up
    print(f"{args.seconds:g} s motions, {'action ' + action if action else 'text'}; device {args.device}; "
          f"torch threads {torch.get_num_threads()}; projector cuda_graph={proj.config.cuda_graph and args.device == 'cuda'}, observation_kernel={proj.env_config.observation_kernel}\n")
    print(f"| batch | steps | kinematic [s] | PhysDiff {args.schedule} [s] | ratio | projection share |\n"
          "|---:|---:|---:|---:|---:|---:|")
    for b, st in cells:
        tk, _ = run(b, st, "none")
        tp, res = run(b, st, args.schedule)
        print(f"| {b} | {st} | {tk:.1f} | {tp:.1f} | {tp / tk:.2f} | {res.timings['projection'] / res.timings['total']:.2f} |",
              flush=True)


if __name__ == "__main__":
    main()
