"""Running observation normalisation (mean / variance, clipped).

Statistics accumulate in float64 with the parallel (Chan et al.) update of count, mean and sum
of squared deviations. The normalisation *applied* is a snapshot of those statistics taken by
:meth:`ObsNormalizer.sync`: PPO syncs once per epoch, after the update, so that the observations
of one rollout and its update are normalised identically (the log-probabilities stored during the
rollout stay valid in the update).

Before the first sync the snapshot is the identity (mean 0, standard deviation 1; still
clipped): the first epoch sees raw observations. Statistics of the first reset alone would be
degenerate (an env reset onto its reference has zero tracking error in every env, so those
features would get a near-zero variance and blow up afterwards).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["ObsNormalizer"]


class ObsNormalizer(nn.Module):
    """``(x - mean) / sqrt(var + eps)`` clipped to ``[-clip, clip]``, over the last axis.

    Args:
        dim: observation size.
        clip: clip bound of normalised values.
        eps: added to the variance.

    Buffers (all in the ``state_dict``): ``count`` (), ``mean`` (dim,), ``m2`` (dim,) float64
    accumulators; ``applied_mean``, ``applied_inv_std`` (dim,) float32, the snapshot in use.
    """

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-8) -> None:
        super().__init__()
        if dim < 1:
            raise ValueError(f"dim: expected a positive size, got {dim}")
        if not clip > 0:
            raise ValueError(f"clip: expected a positive number, got {clip!r}")
        self.dim, self.clip, self.eps = int(dim), float(clip), float(eps)
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("applied_mean", torch.zeros(dim))
        self.register_buffer("applied_inv_std", torch.ones(dim))

    @torch.no_grad()
    def observe(self, x: torch.Tensor) -> None:
        """Add a batch ``[..., dim]`` to the statistics (does not change the applied snapshot)."""
        if x.shape[-1] != self.dim:
            raise ValueError(f"x: expected last axis {self.dim}, got shape {tuple(x.shape)}")
        x = x.reshape(-1, self.dim).to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        b_mean = x.mean(0)
        b_m2 = ((x - b_mean) ** 2).sum(0)
        tot = self.count + n
        delta = b_mean - self.mean
        self.mean += delta * (n / tot)
        self.m2 += b_m2 + delta * delta * (self.count * n / tot)
        self.count.copy_(tot)

    @torch.no_grad()
    def merge(self, count: torch.Tensor | float, mean: torch.Tensor, m2: torch.Tensor) -> None:
        """Add the statistics of another set of observations (its ``count``, ``mean`` (dim,) and
        sum of squared deviations ``m2`` (dim,)) with the parallel (Chan et al.) formula; does not
        change the applied snapshot."""
        count = torch.as_tensor(count, dtype=torch.float64, device=self.count.device).reshape(())
        mean = mean.to(self.mean.device, torch.float64)
        m2 = m2.to(self.m2.device, torch.float64)
        if mean.shape != (self.dim,) or m2.shape != (self.dim,):
            raise ValueError(f"mean, m2: expected shape ({self.dim},), got {tuple(mean.shape)}, {tuple(m2.shape)}")
        if not bool(count >= 0):
            raise ValueError(f"count: expected a non-negative number, got {float(count)}")
        if bool(count == 0):
            return
        tot = self.count + count
        delta = mean - self.mean
        self.mean += delta * (count / tot)
        self.m2 += m2 + delta * delta * (self.count * count / tot)
        self.count.copy_(tot)

    @property
    def var(self) -> torch.Tensor:
        """Population variance of everything observed, (dim,) float64 (1 before any data)."""
        return torch.where(self.count > 0, self.m2 / self.count.clamp_min(1.0), torch.ones_like(self.m2))

    @torch.no_grad()
    def sync(self) -> None:
        """Take a snapshot of the statistics as the normalisation applied from now on."""
        self.applied_mean.copy_(self.mean.to(self.applied_mean.dtype))
        self.applied_inv_std.copy_(torch.rsqrt(self.var + self.eps).to(self.applied_inv_std.dtype))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised, clipped ``x`` ``[..., dim]`` with the applied snapshot."""
        return ((x - self.applied_mean) * self.applied_inv_std).clamp(-self.clip, self.clip)
