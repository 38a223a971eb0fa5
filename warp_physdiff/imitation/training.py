"""Train the imitation policy on a corpus: :func:`train_imitation` (the ``train-imitation`` command)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import torch

from ..body.spec import BodySpec, default_body
from ..policy import Args, TrainResult, train
from .env import ImitationEnv, ImitationEnvConfig
from .library import MotionLibrary

__all__ = ["train_imitation", "torch_device"]


def torch_device(device: str) -> torch.device:
    """The torch device of a Warp device name ("cpu", "cuda", "cuda:0")."""
    import warp as wp

    wp.init()
    try:
        return torch.device(wp.device_to_torch(wp.get_device(device)))
    except Exception as exc:
        raise ValueError(f"device: expected a Warp device such as 'cpu' or 'cuda:0', got {device!r} ({exc})") from None


def train_imitation(corpus: str | Path, out: str | Path, device: str = "cuda:0", num_envs: int = 8192,
                    args: Args = Args(), env_config: ImitationEnvConfig = ImitationEnvConfig(),
                    split: str = "train", max_clips: int | None = None, resume: bool = False,
                    body: BodySpec | None = None,
                    progress_fn: Callable[[int, dict[str, float]], None] | None = None) -> TrainResult:
    """PPO on :class:`ImitationEnv` over one split of a corpus folder.

    Checkpoints go to ``out/checkpoints`` (each holds the env's config, so
    :class:`~warp_physdiff.imitation.projector.PhysicsProjector` can load it), TensorBoard logs
    to ``out/tb``. With ``resume`` it continues from the latest checkpoint in ``out``.
    """
    body = body or default_body()
    lib = MotionLibrary.from_corpus(corpus, split, device=torch_device(device), offsets=body.offsets,
                                    max_clips=max_clips)
    env = ImitationEnv(lib, num_envs=num_envs, config=env_config, body=body, device=device)
    extra = {"env": env.config_dict(), "split": split, "num_clips": lib.num_clips, "num_frames": lib.num_frames}
    return train(env, args, run_dir=out, resume=resume, progress_fn=progress_fn, extra=extra)
