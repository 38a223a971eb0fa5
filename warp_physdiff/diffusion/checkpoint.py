"""Denoiser checkpoints: atomic save, architecture-checked load, export of shipped weights.

A checkpoint is a ``torch.save`` dict:

==================  =================================================================
key                 meaning
==================  =================================================================
``format``          ``"warp_physdiff.diffusion"`` (anything else is refused)
``version``         1
``denoiser``        :class:`DenoiserConfig` as a dict (the architecture)
``scheduler``       :class:`SchedulerConfig` as a dict
``actions``         action names, index = label id (may be empty)
``text_model``      name of the sentence encoder the text input expects ("" = none)
``mean``, ``std``   (D,) float32 feature normalisation (raw = x * std + mean)
``fps``             frame rate of the features (20)
``model``           the weights used for sampling (EMA weights in exported files)
``ema``             training only: EMA weights
``optimizer``       training only: optimizer state
``step``            training only: optimisation steps done
``train``           training only: the training config as a dict
==================  =================================================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..fileio import atomic_path
from .denoiser import DenoiserConfig, MotionDenoiser
from .scheduler import SchedulerConfig

__all__ = ["FORMAT", "DenoiserBundle", "save_checkpoint", "read_checkpoint", "load_denoiser", "export_weights"]

FORMAT = "warp_physdiff.diffusion"
VERSION = 1


@dataclass
class DenoiserBundle:
    """A loaded denoiser with what sampling needs beside it.

    Attributes:
        model: the :class:`MotionDenoiser` (eval mode).
        scheduler_config: the schedule it was trained with.
        actions: action names, index = label id.
        text_model: sentence encoder name the text input expects ("" = none).
        mean: (D,) float32 feature mean.
        std: (D,) float32 feature standard deviation.
        fps: feature frame rate.
    """

    model: MotionDenoiser
    scheduler_config: SchedulerConfig
    actions: list[str]
    text_model: str
    mean: np.ndarray
    std: np.ndarray
    fps: float



def save_checkpoint(path: str | os.PathLike, payload: dict) -> Path:
    """Write ``payload`` (with ``format``/``version`` added) atomically: temp file, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "version": VERSION, **payload}
    with atomic_path(path, suffix=".tmp") as tmp:
        torch.save(data, tmp)
    return path


def read_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    """Load a checkpoint dict, refusing files that are not denoiser checkpoints."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint: {path} not found")
    try:
        data = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:  # a corrupt or foreign file
        raise ValueError(f"checkpoint: {path} is not a readable torch checkpoint ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"checkpoint: {path} is not a diffusion denoiser checkpoint (format {got!r}, "
                         f"expected {FORMAT!r})")
    if data.get("version") != VERSION:
        raise ValueError(f"checkpoint: {path} has version {data.get('version')!r}, expected {VERSION}")
    return data


def check_architecture(stored: dict, expected: DenoiserConfig, where: str) -> None:
    """Raise ``ValueError`` naming every architecture field where ``stored`` differs from ``expected``."""
    exp = expected.to_dict()
    diff = [f"{k}: checkpoint {stored.get(k)!r} vs expected {v!r}" for k, v in exp.items()
            if k != "dropout" and stored.get(k) != v]
    if diff:
        raise ValueError(f"checkpoint: {where} holds another architecture ({'; '.join(diff)})")


def build_model(data: dict, key: str, where: str) -> MotionDenoiser:
    """The :class:`MotionDenoiser` of ``data['denoiser']`` with the weights ``data[key]``."""
    cfg = DenoiserConfig.from_dict(dict(data["denoiser"]))
    model = MotionDenoiser(cfg)
    state = data[key]
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
    if missing or extra or wrong:
        raise ValueError(f"checkpoint: {where} weights do not fit the stored architecture "
                         f"(missing {missing[:3]}, unexpected {extra[:3]}, wrong shape {wrong[:3]})")
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    return model


def load_denoiser(path: str | os.PathLike, device="cpu", expected: DenoiserConfig | None = None) -> DenoiserBundle:
    """Load a training checkpoint (its EMA weights) or an exported weights file for sampling.

    Args:
        path: the ``.pt`` file.
        device: where the model goes.
        expected: if given, the architecture the caller needs; a different one raises ``ValueError``.
    """
    data = read_checkpoint(path)
    if expected is not None:
        check_architecture(data["denoiser"], expected, str(path))
    model = build_model(data, "ema" if "ema" in data else "model", str(path))
    model.to(device).eval()
    return DenoiserBundle(
        model=model,
        scheduler_config=SchedulerConfig(**data["scheduler"]),
        actions=list(data.get("actions", [])),
        text_model=str(data.get("text_model", "")),
        mean=np.asarray(data["mean"], dtype=np.float32),
        std=np.asarray(data["std"], dtype=np.float32),
        fps=float(data.get("fps", 20)),
    )


def export_weights(checkpoint: str | os.PathLike, out: str | os.PathLike, dtype: str = "float16") -> Path:
    """Write the sampling-only file: EMA weights, configs, normalisation, labels.

    Args:
        checkpoint: a training checkpoint (or an exported file).
        out: the file to write.
        dtype: storage of the weights, ``"float16"`` (half the size; loading casts back to float32)
            or ``"float32"``.
    """
    if dtype not in ("float16", "float32"):
        raise ValueError(f"dtype: expected 'float16' or 'float32', got {dtype!r}")
    data = read_checkpoint(checkpoint)
    weights = data["ema"] if "ema" in data else data["model"]
    payload = {k: data[k] for k in ("denoiser", "scheduler", "actions", "text_model", "mean", "std", "fps")}
    payload["model"] = {k: v.detach().to(getattr(torch, dtype)).cpu().contiguous() for k, v in weights.items()}
    payload["trained_steps"] = int(data.get("step", 0))
    return save_checkpoint(out, payload)
