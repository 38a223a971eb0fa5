"""A short imitation training run, to compare settings: does the policy start to learn?

Usage::

    python benchmarks/imitation_learning.py --corpus DIR                  # the paper's summed errors
    python benchmarks/imitation_learning.py --corpus DIR --reward-joint-mean
    python benchmarks/imitation_learning.py --corpus DIR --device cuda:0 --num-envs 8192 \\
        --hidden 1024 1024 512 --minibatch-size 16384 --epochs 200

Prints, every ``--every`` epochs: wall time, mean reward, mean episode length, terminations per
env step, PPO's approximate KL, the value function's explained variance and the mean joint
position error [m]. Nothing is saved.
"""

from __future__ import annotations

import argparse
import time

import torch

from warp_physdiff.imitation.env import ImitationEnv, ImitationEnvConfig
from warp_physdiff.imitation.library import MotionLibrary
from warp_physdiff.imitation.reward import RewardConfig
from warp_physdiff.imitation.training import torch_device
from warp_physdiff.policy import Args, train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", required=True, help="corpus folder")
    p.add_argument("--max-clips", type=int, default=20, help="first N training clips (default 20)")
    p.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    p.add_argument("--num-envs", type=int, default=64, help="envs (default 64)")
    p.add_argument("--epochs", type=int, default=60, help="epochs (default 60)")
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="MLP sizes (default 256 256)")
    p.add_argument("--minibatch-size", type=int, default=512, help="default 512")
    p.add_argument("--policy-lr", type=float, default=2e-5, help="default 2e-5")
    p.add_argument("--value-lr", type=float, default=3e-4, help="default 3e-4")
    p.add_argument("--reward-joint-mean", action="store_true", help="average the reward's errors over the joints")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--every", type=int, default=5, help="print every N epochs (default 5)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    lib = MotionLibrary.from_corpus(a.corpus, "train", device=torch_device(a.device), max_clips=a.max_clips)
    env = ImitationEnv(lib, a.num_envs, ImitationEnvConfig(reward=RewardConfig(joint_mean=a.reward_joint_mean)),
                       device=a.device)
    print(f"{lib.num_clips} clips, {lib.num_frames} frames, {a.num_envs} envs on {a.device}, "
          f"reward errors {'averaged over' if a.reward_joint_mean else 'summed over'} joints", flush=True)
    t0 = time.perf_counter()

    def report(epoch: int, m: dict) -> None:
        if epoch == 1 or epoch % a.every == 0:
            print(f"epoch {epoch:4d} {time.perf_counter() - t0:7.0f} s  reward {m['charts/mean_reward']:.4f}  "
                  f"ep.len {m['charts/mean_episode_length']:5.1f}  term/step {m['charts/terminations_per_env_step']:.4f}  "
                  f"kl {m['losses/approx_kl']:.4f}  expl.var {m['losses/explained_variance']:6.3f}  "
                  f"joint err {m['env/joint_error_m']:.3f} m", flush=True)

    args = Args(epochs=a.epochs, minibatch_size=a.minibatch_size, hidden=tuple(a.hidden), policy_lr=a.policy_lr,
                value_lr=a.value_lr, progress_bar=False)
    train(env, args, progress_fn=report)


if __name__ == "__main__":
    main()
