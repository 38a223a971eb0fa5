"""Preallocated ``[T, B]`` rollout storage on the env's device."""

from __future__ import annotations

import torch

__all__ = ["RolloutStorage"]


class RolloutStorage:
    """One epoch of experience: ``T`` steps of ``B`` envs, allocated once.

    Attributes (all ``[T, B, ...]`` tensors on ``device``):
        obs: normalised observations the actions saw, ``[T, B, obs_dim]``.
        actions: sampled actions, ``[T, B, act_dim]``.
        log_probs: their log-probabilities under the rollout policy, ``[T, B]``.
        values: V(obs), ``[T, B]``.
        rewards: ``[T, B]``.
        terminated: ``[T, B]`` bool.
        truncated: ``[T, B]`` bool.
        final_values: V(final observation) of each step, read where truncated, ``[T, B]``.
    """

    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, act_dim: int,
                 device: torch.device | str) -> None:
        if num_steps < 1 or num_envs < 1:
            raise ValueError(f"num_steps, num_envs: expected positive sizes, got {num_steps}, {num_envs}")
        T, B = int(num_steps), int(num_envs)
        self.num_steps, self.num_envs = T, B
        f = dict(device=device, dtype=torch.float32)
        self.obs = torch.zeros(T, B, obs_dim, **f)
        self.actions = torch.zeros(T, B, act_dim, **f)
        self.log_probs = torch.zeros(T, B, **f)
        self.values = torch.zeros(T, B, **f)
        self.rewards = torch.zeros(T, B, **f)
        self.final_values = torch.zeros(T, B, **f)
        self.terminated = torch.zeros(T, B, device=device, dtype=torch.bool)
        self.truncated = torch.zeros(T, B, device=device, dtype=torch.bool)

    def flat(self, advantages: torch.Tensor, returns: torch.Tensor) -> dict[str, torch.Tensor]:
        """The samples an update needs, flattened to ``[T * B, ...]`` (views, no copies)."""
        n = self.num_steps * self.num_envs
        return {
            "obs": self.obs.reshape(n, -1),
            "actions": self.actions.reshape(n, -1),
            "log_probs": self.log_probs.reshape(n),
            "values": self.values.reshape(n),
            "advantages": advantages.reshape(n),
            "returns": returns.reshape(n),
        }
