"""A pure-torch point-mass env for PPO tests: reach a random target in the plane.

State: position ``x`` (2,) [m]; target ``g`` (2,) [m]. Action (2,): a velocity command clipped
to [-1, 1] m/s, integrated for 0.1 s. Observation ``[x, g - x]`` (4,). Reward
``exp(-4 |g - x|^2)`` per step. Terminated when ``|x|_inf > 2`` (left the arena), truncated
after ``horizon`` steps. Everything batched on the device, with its own generator.
"""

from __future__ import annotations

import torch


class PointMassEnv:
    def __init__(self, num_envs: int = 64, horizon: int = 16, seed: int = 0, device: str = "cpu") -> None:
        self.num_envs, self.obs_dim, self.act_dim = num_envs, 4, 2
        self.horizon = horizon
        self.device = torch.device(device)
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(seed)
        self.x = torch.zeros(num_envs, 2, device=self.device)
        self.g = torch.zeros(num_envs, 2, device=self.device)
        self.t = torch.zeros(num_envs, dtype=torch.long, device=self.device)

    def _obs(self) -> torch.Tensor:
        return torch.cat([self.x, self.g - self.x], -1)

    def _reset_mask(self, mask: torch.Tensor) -> None:
        m = mask[:, None]
        x = torch.rand(self.num_envs, 2, generator=self.gen, device=self.device) * 2 - 1
        g = torch.rand(self.num_envs, 2, generator=self.gen, device=self.device) * 2 - 1
        self.x = torch.where(m, x, self.x)
        self.g = torch.where(m, g, self.g)
        self.t = torch.where(mask, torch.zeros_like(self.t), self.t)

    def reset(self) -> torch.Tensor:
        self._reset_mask(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self._obs()

    def step(self, action: torch.Tensor):
        self.x = self.x + 0.1 * action.clamp(-1.0, 1.0)
        self.t = self.t + 1
        reward = torch.exp(-4.0 * ((self.g - self.x) ** 2).sum(-1))
        terminated = self.x.abs().amax(-1) > 2.0
        truncated = (self.t >= self.horizon) & ~terminated
        final_obs = self._obs()
        self._reset_mask(terminated | truncated)
        info = {"final_obs": final_obs, "log": {"distance": (self.g - self.x).norm(dim=-1).mean()}}
        return self._obs(), reward, terminated, truncated, info

    def state_dict(self) -> dict:
        return {"gen": self.gen.get_state(), "x": self.x.clone(), "g": self.g.clone(), "t": self.t.clone()}

    def load_state_dict(self, s: dict) -> None:
        self.gen.set_state(s["gen"].cpu())
        self.x, self.g, self.t = s["x"].to(self.device), s["g"].to(self.device), s["t"].to(self.device)
