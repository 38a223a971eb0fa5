"""``warp-physdiff train-imitation``: PPO for the imitation policy on a corpus."""

from __future__ import annotations

import argparse

from ..policy import Args


def register(sub) -> None:
    p = sub.add_parser("train-imitation", help="train the imitation policy (PPO) on a corpus",
                       description="Train the physics-projection policy with PPO on a corpus split. "
                                   "Checkpoints (OUT/checkpoints) resume exactly with --resume.")
    d = Args()
    p.add_argument("--corpus", required=True,
                   help="corpus folder (index.json, motions/) or a motion pack .npz (pack-motions)")
    p.add_argument("--out", required=True, help="run folder for checkpoints and TensorBoard logs")
    p.add_argument("--device", default="cuda:0", help="Warp device: cpu, cuda:0 (default cuda:0)")
    p.add_argument("--num-envs", type=int, default=8192, help="parallel envs (default 8192)")
    p.add_argument("--epochs", type=int, default=d.epochs, help=f"total epochs of the run (default {d.epochs})")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    p.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                   help="start a new run from the networks of this PPO checkpoint folder (a fine-tune, e.g. "
                        "with --foot-slip-penalty; any device); with --resume a checkpoint in --out wins")
    p.add_argument("--split", default="train", help="corpus split (default train)")
    p.add_argument("--max-clips", type=int, default=None, help="use only the first N clips of the split")
    p.add_argument("--num-steps", type=int, default=d.num_steps, help=f"rollout length per epoch (default {d.num_steps})")
    p.add_argument("--minibatch-size", type=int, default=d.minibatch_size,
                   help=f"samples per Adam step (default {d.minibatch_size})")
    p.add_argument("--policy-lr", type=float, default=d.policy_lr, help=f"policy learning rate (default {d.policy_lr})")
    p.add_argument("--value-lr", type=float, default=d.value_lr, help=f"value learning rate (default {d.value_lr})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"seed (default {d.seed})")
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every,
                   help=f"epochs between checkpoints (default {d.checkpoint_every})")
    p.add_argument("--keep-checkpoints", type=int, default=d.keep_checkpoints,
                   help=f"most recent checkpoints kept (default {d.keep_checkpoints})")
    p.add_argument("--compact-checkpoints", action="store_true",
                   help="store Adam's moments as bfloat16 (smaller files; resume close, not bitwise)")
    p.add_argument("--time-limit", type=float, default=0.0,
                   help="stop with a checkpoint after this many seconds (0: no limit)")
    p.add_argument("--reward-joint-mean", action="store_true",
                   help="average the reward's per-joint errors instead of summing them (the paper sums)")
    p.add_argument("--foot-slip-penalty", type=float, default=0.0,
                   help="weight of the feet's mean squared slip speed in contact in the reward "
                        "(RewardConfig.foot_slip_penalty; 0, the default, is off)")
    p.add_argument("--foot-skate-penalty", type=float, default=0.0,
                   help="weight of the foot joints' mean horizontal speed while their body is within 2 cm of the "
                        "ground (the Skate metric's rule) in the reward (RewardConfig.foot_skate_penalty; 0 is off)")
    p.add_argument("--wrench-horizontal-force-limit", type=float, default=None, metavar="N",
                   help="bound of the two horizontal residual root force components [N] "
                        "(ImitationEnvConfig.wrench_horizontal_force_limit; default: the force limit, 300 N)")
    p.add_argument("--wrench-down-force-limit", type=float, default=None, metavar="N",
                   help="bound of the downward residual root force [N] (ImitationEnvConfig.wrench_down_force_limit; "
                        "default: the force limit, 300 N; the upward bound stays the force limit)")
    p.add_argument("--hard-start-share", type=float, default=0.0, metavar="X",
                   help="share of episode starts drawn in proportion to the recent termination rate of their "
                        "1 s start segment, the rest uniform (ImitationEnvConfig.hard_start_share; 0, the default, "
                        "is off)")
    p.add_argument("--hard-start-half-life", type=float, default=3200.0, metavar="STEPS",
                   help="half-life of the segments' termination counts [env steps] "
                        "(ImitationEnvConfig.hard_start_half_life; default 3200, 100 epochs of 32 steps)")
    p.add_argument("--hard-start-exclude", nargs="+", default=[], metavar="CLIP",
                   help="clip names or shell patterns the hard starts never draw from, e.g. 'deepmimic_getup-*' "
                        "(ImitationEnvConfig.hard_start_exclude; their uniform starts stay)")
    p.add_argument("--graph-env-step", action=argparse.BooleanOptionalAction, default=True,
                   help="on CUDA, replay each env step as one CUDA graph (ImitationEnvConfig.cuda_graph_step; "
                        "on by default, --no-graph-env-step for the eager step)")
    p.add_argument("--observation-kernel", action="store_true",
                   help="compute the observation in one Warp launch (ImitationEnvConfig.observation_kernel)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--distributed", action="store_true",
                   help="join the torchrun job this process belongs to (one process per GPU): --num-envs is per "
                        "process, --minibatch-size global, a CUDA --device is cuda:LOCAL_RANK, rank 0 writes --out")
    p.add_argument("--backend", choices=("nccl", "gloo"), default=None,
                   help="torch.distributed backend with --distributed (default: nccl with CUDA, else gloo)")
    p.set_defaults(func=run)


def run(a: argparse.Namespace) -> int:
    from ..imitation.env import ImitationEnvConfig
    from ..imitation.reward import RewardConfig
    from ..imitation.training import train_imitation
    from ..fileio import check_writable_folder
    from ..policy import exit_process, init_distributed, shutdown_distributed

    check_writable_folder(a.out, "--out")
    args = Args(seed=a.seed, epochs=a.epochs, num_steps=a.num_steps, minibatch_size=a.minibatch_size,
                policy_lr=a.policy_lr, value_lr=a.value_lr, checkpoint_every=a.checkpoint_every,
                keep_checkpoints=a.keep_checkpoints, compact_checkpoints=a.compact_checkpoints,
                time_limit_s=a.time_limit, progress_bar=not a.no_progress)
    world = init_distributed(a.backend) if a.distributed else None
    try:
        res = train_imitation(a.corpus, a.out, device=a.device, num_envs=a.num_envs, args=args,
                              env_config=ImitationEnvConfig(seed=a.seed, reward=RewardConfig(joint_mean=a.reward_joint_mean,
                                                                                                 foot_slip_penalty=a.foot_slip_penalty,
                                                                                                 foot_skate_penalty=a.foot_skate_penalty),
                                                            wrench_horizontal_force_limit=a.wrench_horizontal_force_limit,
                                                            wrench_down_force_limit=a.wrench_down_force_limit,
                                                            hard_start_share=a.hard_start_share,
                                                            hard_start_half_life=a.hard_start_half_life,
                                                            hard_start_exclude=tuple(a.hard_start_exclude),
                                                            cuda_graph_step=a.graph_env_step,
                                                            observation_kernel=a.observation_kernel),
                              split=a.split, max_clips=a.max_clips,
                              resume=a.resume, world=world, init_from=a.init_from)
    finally:
        shutdown_distributed()
    if world is None or world.is_main:
        last = res.metrics[-1] if res.metrics else {}
        print(f"epochs done: {res.epoch}; checkpoint: {res.checkpoint}; "
              f"mean reward {last.get('charts/mean_reward', float('nan')):.4f}; "
              f"env steps/s {last.get('charts/env_steps_per_s', float('nan')):.0f}")
    if world is not None:
        exit_process(0)  # a finished rank skips the teardown where gloo now and then aborts
    return 0
