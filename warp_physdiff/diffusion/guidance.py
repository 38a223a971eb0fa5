"""Classifier-free guidance as a wrapper around a conditional x0 denoiser (MDM's form).

``x0 = x0_uncond + scale * (x0_cond - x0_uncond)``; scale 1 is the conditional model alone and
0 the unconditional one. Both branches run as one batch of 2B through the wrapped model.
"""

from __future__ import annotations

import torch
from torch import nn

from .denoiser import Condition

__all__ = ["ClassifierFreeGuidance", "DEFAULT_GUIDANCE_SCALE"]

DEFAULT_GUIDANCE_SCALE = 2.5
"""PhysDiff's and MDM's guidance scale."""


class ClassifierFreeGuidance(nn.Module):
    """Guided x0 prediction with the same call signature as the wrapped denoiser.

    Args:
        model: a denoiser ``model(x, timesteps, cond, mask) -> x0`` trained with condition dropout.
        scale: guidance scale (>= 0).
    """

    def __init__(self, model: nn.Module, scale: float = DEFAULT_GUIDANCE_SCALE) -> None:
        super().__init__()
        if not (isinstance(scale, (int, float)) and scale >= 0):
            raise ValueError(f"scale: expected a number >= 0, got {scale!r}")
        self.model = model
        self.scale = float(scale)

    @property
    def config(self):
        return self.model.config

    def forward(self, x: torch.Tensor, timesteps: torch.Tensor, cond: Condition,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, D) guided x0 for ``x`` (B, T, D) at ``timesteps`` (B,) under ``cond``."""
        if self.scale == 1.0:
            return self.model(x, timesteps, cond, mask)
        B = x.shape[0]
        t = torch.as_tensor(timesteps, device=x.device).long()
        if t.ndim == 0:
            t = t.expand(B)
        keep_none = torch.zeros(B, dtype=torch.bool, device=x.device)
        both = Condition.cat(cond, cond.dropped(keep_none))
        out = self.model(torch.cat([x, x], 0), torch.cat([t, t], 0), both,
                         None if mask is None else torch.cat([mask, mask], 0))
        out_cond, out_uncond = out[:B], out[B:]
        return out_uncond + self.scale * (out_cond - out_uncond)
