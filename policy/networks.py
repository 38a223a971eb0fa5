"""Policy and value networks of PhysDiff's imitation policy.

The policy is a Gaussian whose mean comes from an MLP (hidden sizes (1024, 1024, 512), ReLU) and
whose diagonal standard deviation is **fixed** (0.173 in every action dimension, not learned);
the value function is a separate MLP of the same trunk shape. Both read *normalised*
observations (see :mod:`.normalizer`); :class:`ActorCritic` bundles the normaliser and both
networks so that one ``state_dict`` holds everything inference needs.

Shapes: observations ``[..., obs_dim]``, actions ``[..., act_dim]``, values and log-probabilities
``[...]`` (any leading shape, typically ``[B]`` or ``[T, B]``).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .normalizer import ObsNormalizer

__all__ = ["mlp", "GaussianPolicy", "ValueNetwork", "ActorCritic", "gaussian_log_prob"]


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, out_gain: float) -> nn.Sequential:
    """ReLU MLP ``in_dim -> hidden... -> out_dim``; orthogonal init (gain sqrt 2), last layer ``out_gain``."""
    if in_dim < 1 or out_dim < 1:
        raise ValueError(f"in_dim, out_dim: expected positive sizes, got {in_dim}, {out_dim}")
    if any(h < 1 for h in hidden):
        raise ValueError(f"hidden: expected positive layer sizes, got {hidden}")
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        lin = nn.Linear(d, h)
        nn.init.orthogonal_(lin.weight, math.sqrt(2.0))
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.ReLU()]
        d = h
    out = nn.Linear(d, out_dim)
    nn.init.orthogonal_(out.weight, out_gain)
    nn.init.zeros_(out.bias)
    layers.append(out)
    return nn.Sequential(*layers)


def gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Log-density of a diagonal Gaussian, summed over the last axis: ``[..., A] -> [...]``."""
    z = (action - mean) / std
    return (-0.5 * z * z - torch.log(std) - 0.5 * math.log(2.0 * math.pi)).sum(-1)


class GaussianPolicy(nn.Module):
    """Gaussian policy with an MLP mean and a fixed diagonal standard deviation.

    Args:
        obs_dim: observation size.
        act_dim: action size.
        hidden: hidden layer sizes of the mean MLP.
        action_std: the fixed standard deviation of every action dimension.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (1024, 1024, 512),
                 action_std: float = 0.173) -> None:
        super().__init__()
        if not (action_std > 0 and math.isfinite(action_std)):
            raise ValueError(f"action_std: expected a positive number, got {action_std!r}")
        # A small last layer makes the initial mean close to 0 (a zero action).
        self.mean_net = mlp(obs_dim, tuple(hidden), act_dim, out_gain=0.01)
        self.register_buffer("std", torch.full((act_dim,), float(action_std)))

    def forward(self, obs_n: torch.Tensor) -> torch.Tensor:
        """Mean action ``[..., act_dim]`` of normalised observations ``[..., obs_dim]``."""
        return self.mean_net(obs_n)

    def log_prob(self, obs_n: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Log-probability ``[...]`` of ``action`` ``[..., act_dim]``."""
        return gaussian_log_prob(action, self(obs_n), self.std)


class ValueNetwork(nn.Module):
    """State-value MLP: normalised observations ``[..., obs_dim]`` -> values ``[...]``."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (1024, 1024, 512)) -> None:
        super().__init__()
        self.net = mlp(obs_dim, tuple(hidden), 1, out_gain=1.0)

    def forward(self, obs_n: torch.Tensor) -> torch.Tensor:
        return self.net(obs_n).squeeze(-1)


class ActorCritic(nn.Module):
    """Observation normaliser, policy and value network together.

    Args:
        obs_dim: observation size.
        act_dim: action size.
        hidden: hidden sizes of both MLPs (separate networks of the same shape).
        action_std: fixed policy standard deviation.
        obs_clip: normalised observations are clipped to ``[-obs_clip, obs_clip]``.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (1024, 1024, 512),
                 action_std: float = 0.173, obs_clip: float = 5.0) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = int(obs_dim), int(act_dim), tuple(hidden)
        self.normalizer = ObsNormalizer(obs_dim, clip=obs_clip)
        self.actor = GaussianPolicy(obs_dim, act_dim, hidden, action_std)
        self.critic = ValueNetwork(obs_dim, hidden)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True,
            generator: torch.Generator | None = None) -> torch.Tensor:
        """Action ``[..., act_dim]`` for raw observations ``[..., obs_dim]`` (the mean if deterministic)."""
        mean = self.actor(self.normalizer(obs))
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        return mean + self.actor.std * noise
