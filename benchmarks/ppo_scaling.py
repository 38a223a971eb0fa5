"""PPO on the imitation env across GPUs: throughput and scaling efficiency at 1, 2, 4, 8 GPUs.

Weak scaling: every rank steps ``--num-envs`` envs (8192, the paper's count on one GPU), the
global mini-batch is ``--rank-minibatch`` (16,384) times the number of ranks, so each rank does
the same number of Adam steps per epoch as one GPU alone. One line of JSON per run is appended
to ``--results`` by rank 0; ``--report`` prints the table.

Usage (one host with 8 GPUs; NVLink multicast stays off)::

    export NCCL_NVLS_ENABLE=0
    python benchmarks/ppo_scaling.py --corpus train.npz --results scaling.jsonl            # 1 GPU, no torch.distributed
    for n in 1 2 4 8; do
      torchrun --standalone --nproc_per_node $n benchmarks/ppo_scaling.py --corpus train.npz --results scaling.jsonl
    done
    python benchmarks/ppo_scaling.py --report scaling.jsonl

``--corpus`` is a corpus folder or a motion pack (``warp-physdiff pack-motions``). Each run
trains ``--epochs`` epochs (default 12) and times those after ``--warmup`` (default 2: kernel
loads, CUDA graph capture, allocator warm-up). Per run it records the median epoch time, the
rollout and update parts of it, global env steps per second (rollout only) and samples per
second over the whole epoch, and the peak GPU memory of rank 0. The table gives the speed-up of
samples per second over the 1-GPU run without torch.distributed (or the 1-rank torchrun run when
that is missing) and the scaling efficiency, speed-up / GPUs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import torch


def _run(a: argparse.Namespace) -> None:
    from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig
    from warp_physdiff.imitation.library import MotionLibrary
    from warp_physdiff.imitation.reward import RewardConfig
    from warp_physdiff.imitation.training import torch_device
    from warp_physdiff.policy import Args, exit_process, init_distributed, shutdown_distributed, train

    world = init_distributed(a.backend) if "RANK" in os.environ else None
    W = world.world_size if world is not None else 1
    rank = world.rank if world is not None else 0
    device = a.device
    if world is not None and device.startswith("cuda"):
        device = f"cuda:{world.local_rank}"
    torch.set_num_threads(a.threads)
    lib = MotionLibrary.from_corpus(a.corpus, "train", device=torch_device(device), max_clips=a.max_clips)
    cfg = ImitationEnvConfig(seed=a.seed, env_id_offset=rank * a.num_envs, reward=RewardConfig(joint_mean=True))
    env = ImitationEnv(lib, a.num_envs, cfg, device=device)
    args = Args(seed=a.seed, epochs=a.epochs, minibatch_size=a.rank_minibatch * W, hidden=tuple(a.hidden),
                checkpoint_every=0, progress_bar=False)
    metrics: list[dict] = []
    t0 = time.perf_counter()
    try:
        train(env, args, progress_fn=lambda e, m: metrics.append(m), world=world)
    finally:
        shutdown_distributed()
    wall = time.perf_counter() - t0
    if rank != 0:
        exit_process(0)
    timed = metrics[a.warmup:]
    if not timed:
        raise ValueError(f"--epochs: expected more than --warmup = {a.warmup}, got {a.epochs}")
    batch = a.num_envs * W * args.num_steps
    epoch_s = statistics.median(m["charts/epoch_time_s"] for m in timed)
    rollout_s = statistics.median(batch / m["charts/env_steps_per_s"] for m in timed)
    row = {
        "mode": "distributed" if world is not None else "single",
        "gpus": W, "device": torch.cuda.get_device_name(torch_device(device)) if device.startswith("cuda") else "cpu",
        "envs_per_rank": a.num_envs, "global_envs": a.num_envs * W, "samples_per_epoch": batch,
        "global_minibatch": args.minibatch_size, "hidden": list(args.hidden), "clips": lib.num_clips,
        "epochs_timed": len(timed), "epoch_s": epoch_s, "rollout_s": rollout_s, "update_s": epoch_s - rollout_s,
        "env_steps_per_s": statistics.median(m["charts/env_steps_per_s"] for m in timed),
        "samples_per_s": batch / epoch_s, "wall_s": wall,
        "peak_mem_gib_rank0": (torch.cuda.max_memory_allocated(torch_device(device)) / 2**30
                               if device.startswith("cuda") else None),
        "nccl_nvls_enable": os.environ.get("NCCL_NVLS_ENABLE"),
    }
    print(json.dumps(row), flush=True)
    if a.results:
        with open(a.results, "a") as f:
            f.write(json.dumps(row) + "\n")
    if world is not None:
        exit_process(0)  # a finished rank skips the teardown where gloo now and then aborts


def _report(path: str) -> None:
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    if not rows:
        raise ValueError(f"--report: no results in {path}")
    base = next((r for r in rows if r["mode"] == "single"), None) or next((r for r in rows if r["gpus"] == 1), rows[0])
    print(f"baseline: {base['mode']} run on {base['gpus']} GPU(s), {base['samples_per_s']:.0f} samples/s")
    print("| mode | GPUs | envs | epoch [s] | rollout [s] | update [s] | env steps/s | samples/s | speed-up | efficiency |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        sp = r["samples_per_s"] / base["samples_per_s"] * base["gpus"]
        print(f"| {r['mode']} | {r['gpus']} | {r['global_envs']} | {r['epoch_s']:.3f} | {r['rollout_s']:.3f} | "
              f"{r['update_s']:.3f} | {r['env_steps_per_s']:.0f} | {r['samples_per_s']:.0f} | {sp:.2f} | "
              f"{sp / r['gpus']:.2f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", help="corpus folder or motion pack (.npz)")
    p.add_argument("--report", help="print the table of a --results file and exit")
    p.add_argument("--results", help="append each run's JSON line to this file")
    p.add_argument("--device", default="cuda", help="Warp device; under torchrun a CUDA device is cuda:LOCAL_RANK")
    p.add_argument("--backend", choices=("nccl", "gloo"), default=None, help="default: nccl with CUDA, else gloo")
    p.add_argument("--num-envs", type=int, default=8192, help="envs per rank (default 8192)")
    p.add_argument("--rank-minibatch", type=int, default=16384, help="mini-batch per rank (default 16384)")
    p.add_argument("--hidden", type=int, nargs="+", default=[1024, 1024, 512], help="MLP sizes (paper's)")
    p.add_argument("--max-clips", type=int, default=None, help="first N training clips")
    p.add_argument("--epochs", type=int, default=12, help="epochs per run (default 12)")
    p.add_argument("--warmup", type=int, default=2, help="untimed first epochs (default 2)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads per process (default 1)")
    a = p.parse_args()
    if a.report:
        _report(a.report)
        return
    if not a.corpus:
        p.error("--corpus is required (or --report)")
    _run(a)


if __name__ == "__main__":
    main()
