"""Text/action-to-motion generation: a loaded denoiser + guidance + scheduler + sampling loop.

:class:`MotionGenerator` turns prompts (text, action names, or both) and lengths (frames at the
features' 20 fps) into raw (unnormalised) HumanML3D feature sequences. Its ``x0_hook`` receives and
returns raw features too, so a physics projection never sees the model's normalisation.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import torch

from .checkpoint import DenoiserBundle, load_denoiser
from .denoiser import Condition
from .guidance import DEFAULT_GUIDANCE_SCALE, ClassifierFreeGuidance
from .sampler import X0Hook, sample_loop
from .scheduler import DiffusionScheduler
from .text_encoder import check_texts

__all__ = ["MotionGenerator", "shipped_weights"]

SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / "assets" / "diffusion" / "denoiser.pt"


def shipped_weights() -> Path:
    """Path of the denoiser weights shipped with the package (``FileNotFoundError`` if none is)."""
    if not SHIPPED_WEIGHTS.is_file():
        raise FileNotFoundError(f"no shipped denoiser weights at {SHIPPED_WEIGHTS}; pass a checkpoint path")
    return SHIPPED_WEIGHTS


class MotionGenerator:
    """Sample motions from a trained denoiser.

    Args:
        bundle: a :class:`~warp_physdiff.diffusion.checkpoint.DenoiserBundle`.
        text_encoder: encoder for text prompts (made on first use when None and the model takes text).
        device: torch device for sampling.
    """

    def __init__(self, bundle: DenoiserBundle, text_encoder=None, device="cpu") -> None:
        self.bundle = bundle
        self.device = torch.device(device)
        self.model = bundle.model.to(self.device).eval()
        self.text_encoder = text_encoder
        self._mean = torch.from_numpy(bundle.mean).to(self.device)
        self._std = torch.from_numpy(bundle.std).to(self.device)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike | None = None, device="cpu", text_encoder=None) -> "MotionGenerator":
        """Load a checkpoint or exported weights file (None = the weights shipped in ``assets/diffusion``)."""
        if path is None:
            path = shipped_weights()
        return cls(load_denoiser(path, device), text_encoder, device)

    @property
    def max_frames(self) -> int:
        return self.model.config.max_frames

    @property
    def fps(self) -> float:
        return self.bundle.fps

    def normalize(self, features: torch.Tensor) -> torch.Tensor:
        """Raw (..., D) features -> the model's normalised space."""
        return (features - self._mean) / self._std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised (..., D) -> raw HumanML3D features."""
        return x * self._std + self._mean

    def condition(self, texts: Sequence[str] | None, actions: Sequence[str] | None, batch: int) -> Condition:
        """The :class:`Condition` of ``batch`` prompts (text and/or action names)."""
        cfg = self.model.config
        cond = Condition()
        if texts is not None:
            texts = check_texts(texts)
            if len(texts) != batch:
                raise ValueError(f"texts: expected {batch} prompts (one per length), got {len(texts)}")
            if not cfg.text_dim:
                raise ValueError("texts: this model was trained without text conditioning; give actions")
            if self.text_encoder is None:
                from .text_encoder import TextEncoder

                self.text_encoder = TextEncoder()
            if self.bundle.text_model and self.text_encoder.name != self.bundle.text_model:
                raise ValueError(f"text_encoder: model expects {self.bundle.text_model!r}, got {self.text_encoder.name!r}")
            cond.text_emb = torch.from_numpy(self.text_encoder.encode(texts)).to(self.device)
        if actions is not None:
            if isinstance(actions, str):
                raise ValueError("actions: expected a list of action names, got a single string")
            actions = list(actions)
            if len(actions) != batch:
                raise ValueError(f"actions: expected {batch} names (one per length), got {len(actions)}")
            if not cfg.num_actions:
                raise ValueError("actions: this model was trained without action labels; give texts")
            known = {n: i for i, n in enumerate(self.bundle.actions)}
            bad = [a for a in actions if a not in known]
            if bad:
                raise ValueError(f"actions: unknown action name(s) {bad}; known: {self.bundle.actions}")
            cond.action = torch.tensor([known[a] for a in actions], dtype=torch.long, device=self.device)
        return cond

    def generate(
        self,
        lengths: Sequence[int],
        texts: Sequence[str] | None = None,
        actions: Sequence[str] | None = None,
        *,
        guidance_scale: float = DEFAULT_GUIDANCE_SCALE,
        num_inference_steps: int | None = None,
        method: str | None = None,
        x0_hook: X0Hook | None = None,
        hook_steps: Iterable[int] | None = None,
        seed: int = 0,
        progress: bool = True,
    ) -> list[np.ndarray]:
        """Generate one motion per entry of ``lengths``.

        Args:
            lengths: frames per motion at ``fps`` (20), each in [1, max_frames].
            texts: one prompt per motion (or None).
            actions: one action name per motion (or None); with neither, sampling is unconditional.
            guidance_scale: classifier-free guidance scale (2.5 = PhysDiff/MDM).
            num_inference_steps: sampling steps (default: the schedule's, 50).
            method: ``"ddpm"`` or ``"ddim"`` (default: the schedule's).
            x0_hook: ``hook(x0, step_index, t) -> x0`` on raw (B, T, D) features at ``hook_steps``
                (frames past each motion's length are padding: return them unchanged).
            hook_steps: step indices (0 = noisiest) where the hook runs (default: all steps).
            seed: seed of the noise.
            progress: tqdm bar.

        Returns:
            list of (L_i, D) float32 raw HumanML3D features.
        """
        if isinstance(lengths, (int, np.integer)):
            raise ValueError("lengths: expected a list of frame counts, got a single number")
        lengths = [int(n) for n in lengths]
        if not lengths:
            raise ValueError("lengths: expected at least one frame count")
        for i, n in enumerate(lengths):
            if not (1 <= n <= self.max_frames):
                raise ValueError(f"lengths[{i}]: expected 1 to {self.max_frames} frames "
                                 f"({self.max_frames / self.fps:.1f} s at {self.fps:g} fps), got {n}")
        cond = self.condition(texts, actions, len(lengths))
        sc = self.bundle.scheduler_config
        if method is not None:
            sc = type(sc)(**{**sc.__dict__, "method": method})
        scheduler = DiffusionScheduler(sc)
        model = ClassifierFreeGuidance(self.model, guidance_scale)
        hook = None
        if x0_hook is not None:
            def hook(x0, i, t):
                return self.normalize(x0_hook(self.denormalize(x0), i, t))
        gen = torch.Generator(device=self.device).manual_seed(int(seed))
        x = sample_loop(model, scheduler, cond, torch.tensor(lengths), num_inference_steps=num_inference_steps,
                        x0_hook=hook, hook_steps=hook_steps, generator=gen, device=self.device, progress=progress)
        raw = self.denormalize(x).float().cpu().numpy()
        return [raw[i, :n].copy() for i, n in enumerate(lengths)]
