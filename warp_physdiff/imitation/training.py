"""Train the imitation policy on a corpus: :func:`train_imitation` (the ``train-imitation`` command)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import torch

from ..body.spec import BodySpec, default_body
from ..policy import Args, Distributed, TrainResult, check_init_from, train
from .env import ImitationEnv, ImitationEnvConfig
from .library import MotionLibrary

__all__ = ["train_imitation", "torch_device"]


def torch_device(device: str) -> torch.device:
    """The torch device of a Warp device name ("cpu", "cuda", "cuda:0")."""
    import warp as wp

    from ..devices import warp_device

    return torch.device(wp.device_to_torch(warp_device(device)))


def train_imitation(corpus: str | Path, out: str | Path, device: str = "cuda:0", num_envs: int = 8192,
                    args: Args = Args(), env_config: ImitationEnvConfig = ImitationEnvConfig(),
                    split: str = "train", max_clips: int | None = None, resume: bool = False,
                    body: BodySpec | None = None,
                    progress_fn: Callable[[int, dict[str, float]], None] | None = None,
                    world: Distributed | None = None,
                    init_from: str | Path | None = None) -> TrainResult:
    """PPO on :class:`ImitationEnv` over one split of a corpus folder.

    Checkpoints go to ``out/checkpoints`` (each holds the env's config, so
    :class:`~warp_physdiff.imitation.projector.PhysicsProjector` can load it), TensorBoard logs
    to ``out/tb``. With ``resume`` it continues from the latest checkpoint in ``out``;
    ``init_from`` (a PPO checkpoint folder) starts a new run from its networks (a fine-tune, see
    :func:`~warp_physdiff.policy.train`).

    With ``world`` (this process is one rank of a ``torchrun`` job, see
    :mod:`warp_physdiff.policy.distributed`): ``num_envs`` envs run on each rank, a CUDA
    ``device`` means ``cuda:LOCAL_RANK``, rank ``r``'s envs get the global ids
    ``env_id_offset + r * num_envs ...`` (distinct episode streams), ``args.minibatch_size`` is
    the global mini-batch, and rank 0 writes the checkpoints and logs in ``out``.
    """
    check_init_from(init_from)  # before the corpus is read
    if world is not None:
        if device.startswith("cuda"):
            device = f"cuda:{world.local_rank}"
        env_config = dataclasses.replace(env_config, env_id_offset=env_config.env_id_offset + world.rank * num_envs)
    body = body or default_body()
    lib = MotionLibrary.from_corpus(corpus, split, device=torch_device(device), offsets=body.offsets,
                                    max_clips=max_clips)
    env = ImitationEnv(lib, num_envs=num_envs, config=env_config, body=body, device=device)
    extra = {"env": env.config_dict(), "split": split, "num_clips": lib.num_clips, "num_frames": lib.num_frames}
    if world is not None:
        extra["world_size"] = world.world_size
    return train(env, args, run_dir=out, resume=resume, progress_fn=progress_fn, extra=extra, world=world,
                 init_from=init_from)
