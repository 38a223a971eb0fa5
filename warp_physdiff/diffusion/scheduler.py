"""Diffusion noise schedule and reverse steps (DDPM posterior and DDIM), diffusers style.

The model predicts the clean sample x0 (MDM's choice, diffusers' ``prediction_type="sample"``).
Training draws ``t`` in ``[0, num_train_timesteps)`` and noises with :meth:`DiffusionScheduler.add_noise`;
sampling calls :meth:`DiffusionScheduler.set_timesteps` once (respacing the 1000-step chain to, say,
50 steps, as in improved-DDPM's ``space_timesteps``) and then :meth:`DiffusionScheduler.step` per step.

Notation (index ``t`` on the training chain, 0 = least noisy):
``alpha_bar[t] = prod_{s<=t} (1 - beta[s])``, ``x_t = sqrt(alpha_bar[t]) x0 + sqrt(1 - alpha_bar[t]) eps``.
The cosine schedule (Nichol & Dhariwal 2021) sets
``alpha_bar(t) = f(t) / f(0)``, ``f(t) = cos(((t / T) + s) / (1 + s) * pi / 2)^2``, ``s = 0.008``,
with ``beta[t] = min(1 - alpha_bar(t + 1) / alpha_bar(t), 0.999)``.

After respacing to timesteps ``tau_0 < ... < tau_{K-1}`` the chain has
``alpha_bar'_k = alpha_bar[tau_k]`` and ``beta'_k = 1 - alpha_bar'_k / alpha_bar'_{k-1}``
(``alpha_bar'_{-1} = 1``); the DDPM posterior ``q(x_{k-1} | x_k, x0)`` on that chain has
mean ``c0 x0 + ct x_k`` with ``c0 = beta'_k sqrt(alpha_bar'_{k-1}) / (1 - alpha_bar'_k)``,
``ct = (1 - alpha_bar'_{k-1}) sqrt(1 - beta'_k) / (1 - alpha_bar'_k)``, and variance
``beta'_k (1 - alpha_bar'_{k-1}) / (1 - alpha_bar'_k)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["SchedulerConfig", "SchedulerOutput", "DiffusionScheduler", "cosine_alpha_bar"]


def cosine_alpha_bar(num_train_timesteps: int, s: float = 0.008, max_beta: float = 0.999) -> np.ndarray:
    """Cumulative signal level ``alpha_bar[t]`` of the cosine schedule, float64, shape (T,).

    Built from the clipped betas (as improved-DDPM does), so ``alpha_bar`` is exactly the
    product of ``1 - beta``.
    """
    if num_train_timesteps < 1:
        raise ValueError(f"num_train_timesteps: expected a positive integer, got {num_train_timesteps}")
    T = num_train_timesteps

    def f(t):
        return math.cos((t / T + s) / (1 + s) * math.pi / 2) ** 2

    betas = np.array([min(1.0 - f(t + 1) / f(t), max_beta) for t in range(T)], dtype=np.float64)
    return np.cumprod(1.0 - betas)


@dataclass
class SchedulerConfig:
    """Noise schedule and sampler settings."""

    num_train_timesteps: int = 1000
    """Length of the training chain."""
    num_inference_steps: int = 50
    """Default number of sampling steps after respacing."""
    method: str = "ddpm"
    """Reverse step: ``"ddpm"`` (posterior sampling) or ``"ddim"``."""
    ddim_eta: float = 0.0
    """DDIM stochasticity (0 = deterministic, 1 = DDPM-like variance)."""
    clip_sample: float = 0.0
    """If > 0, clamp the x0 prediction to [-clip_sample, clip_sample] before a step (0 = off)."""


@dataclass
class SchedulerOutput:
    """Result of one reverse step.

    Attributes:
        prev_sample: (B, T, D) the sample at the next (less noisy) timestep.
        pred_original_sample: (B, T, D) the x0 the step used.
    """

    prev_sample: torch.Tensor
    pred_original_sample: torch.Tensor


class DiffusionScheduler:
    """Cosine-schedule DDPM/DDIM scheduler for x0-predicting models.

    Attributes:
        config: the :class:`SchedulerConfig`.
        alphas_cumprod: (num_train_timesteps,) float64 numpy ``alpha_bar`` of the training chain.
        betas: (num_train_timesteps,) float64 numpy betas of the training chain.
        timesteps: (K,) int64 torch, the sampling timesteps in descending order (set by
            :meth:`set_timesteps`).
    """

    def __init__(self, config: SchedulerConfig | None = None) -> None:
        self.config = config or SchedulerConfig()
        c = self.config
        if c.method not in ("ddpm", "ddim"):
            raise ValueError(f"method: expected 'ddpm' or 'ddim', got {c.method!r}")
        if not (0.0 <= c.ddim_eta <= 1.0):
            raise ValueError(f"ddim_eta: expected a number in [0, 1], got {c.ddim_eta}")
        self.alphas_cumprod = cosine_alpha_bar(c.num_train_timesteps)
        prev = np.concatenate([[1.0], self.alphas_cumprod[:-1]])
        self.betas = 1.0 - self.alphas_cumprod / prev
        self._sqrt_ab = torch.from_numpy(np.sqrt(self.alphas_cumprod))
        self._sqrt_1mab = torch.from_numpy(np.sqrt(1.0 - self.alphas_cumprod))
        self._device_tables: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        self.set_timesteps(c.num_inference_steps)

    @property
    def num_train_timesteps(self) -> int:
        return self.config.num_train_timesteps

    # ------------------------------------------------------------------ training
    def add_noise(self, original_samples: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """``x_t = sqrt(alpha_bar[t]) x0 + sqrt(1 - alpha_bar[t]) noise``.

        Args:
            original_samples: (B, ...) x0.
            noise: same shape, standard normal.
            timesteps: (B,) int64 training-chain indices (range checked for CPU tensors).
        """
        if noise.shape != original_samples.shape:
            raise ValueError(f"noise: expected shape {tuple(original_samples.shape)}, got {tuple(noise.shape)}")
        t = self._check_train_t(timesteps, original_samples.shape[0]).to(original_samples.device)
        shape = (-1,) + (1,) * (original_samples.ndim - 1)
        sqrt_ab, sqrt_1mab = self._tables(original_samples.device)
        a = sqrt_ab[t].to(original_samples.dtype).view(shape)
        b = sqrt_1mab[t].to(original_samples.dtype).view(shape)
        return a * original_samples + b * noise

    def _tables(self, device) -> tuple[torch.Tensor, torch.Tensor]:
        """``sqrt(alpha_bar)`` and ``sqrt(1 - alpha_bar)`` on ``device`` (copied once per device)."""
        key = str(torch.device(device))
        if key not in self._device_tables:
            self._device_tables[key] = (self._sqrt_ab.to(device), self._sqrt_1mab.to(device))
        return self._device_tables[key]

    def sample_timesteps(self, batch_size: int, device, generator: torch.Generator | None = None) -> torch.Tensor:
        """(batch_size,) int64 timesteps drawn uniformly from the training chain."""
        return torch.randint(0, self.num_train_timesteps, (batch_size,), device=device, generator=generator)

    def _check_train_t(self, timesteps, batch: int) -> torch.Tensor:
        t = torch.as_tensor(timesteps).long()
        if t.ndim == 0:
            t = t.expand(batch)
        if t.shape != (batch,):
            raise ValueError(f"timesteps: expected shape ({batch},), got {tuple(t.shape)}")
        # The range is checked on CPU tensors only: on an accelerator it would stall every step.
        if t.device.type == "cpu" and t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.num_train_timesteps):
            raise ValueError(f"timesteps: expected integers in [0, {self.num_train_timesteps}), got "
                             f"[{int(t.min())}, {int(t.max())}]")
        return t

    # ------------------------------------------------------------------ sampling
    def set_timesteps(self, num_inference_steps: int) -> None:
        """Respace the chain to ``num_inference_steps`` evenly spaced timesteps (0 and T-1 included).

        Sets ``timesteps`` (descending) and the respaced ``alpha_bar'``, ``beta'`` and posterior
        coefficients (float64 numpy arrays in ascending order: ``respaced_alphas_cumprod``,
        ``respaced_betas``, ``posterior_variance``, ``posterior_mean_coef_x0``,
        ``posterior_mean_coef_xt``).
        """
        T = self.num_train_timesteps
        if not isinstance(num_inference_steps, (int, np.integer)) or not (1 <= num_inference_steps <= T):
            raise ValueError(f"num_inference_steps: expected an integer in [1, {T}], got {num_inference_steps!r}")
        K = int(num_inference_steps)
        if K == 1:
            tau = np.array([T - 1], dtype=np.int64)
        else:
            tau = np.unique(np.round(np.linspace(0, T - 1, K)).astype(np.int64))
        self.num_inference_steps = len(tau)
        self._tau = tau
        ab = self.alphas_cumprod[tau]
        ab_prev = np.concatenate([[1.0], ab[:-1]])
        beta = 1.0 - ab / ab_prev
        self.respaced_alphas_cumprod = ab
        self.respaced_alphas_cumprod_prev = ab_prev
        self.respaced_betas = beta
        self.posterior_variance = beta * (1.0 - ab_prev) / (1.0 - ab)
        self.posterior_mean_coef_x0 = beta * np.sqrt(ab_prev) / (1.0 - ab)
        self.posterior_mean_coef_xt = (1.0 - ab_prev) * np.sqrt(1.0 - beta) / (1.0 - ab)
        self._k_of_t = {int(t): k for k, t in enumerate(tau)}
        self.timesteps = torch.from_numpy(tau[::-1].copy())

    def step(self, model_output: torch.Tensor, timestep: int, sample: torch.Tensor,
             generator: torch.Generator | None = None) -> SchedulerOutput:
        """One reverse step from ``sample`` (x_t at ``timestep``) given the x0 prediction.

        Args:
            model_output: (B, T, D) predicted x0.
            timestep: one of ``self.timesteps`` (training-chain index).
            sample: (B, T, D) current noisy sample x_t.
            generator: torch generator for the step's noise.

        Returns:
            :class:`SchedulerOutput` with the sample at the previous sampling timestep (the
            returned sample at the last step, ``timestep == self.timesteps[-1]``, is x0 itself).
        """
        if model_output.shape != sample.shape:
            raise ValueError(f"model_output: expected shape {tuple(sample.shape)}, got {tuple(model_output.shape)}")
        t = int(timestep)
        if t not in self._k_of_t:
            raise ValueError(f"timestep: {t} is not one of the {self.num_inference_steps} sampling timesteps "
                             "(call set_timesteps and use scheduler.timesteps)")
        k = self._k_of_t[t]
        x0 = model_output
        if self.config.clip_sample > 0:
            x0 = x0.clamp(-self.config.clip_sample, self.config.clip_sample)
        if k == 0:
            return SchedulerOutput(prev_sample=x0, pred_original_sample=x0)
        dt = sample.dtype
        gen_device = generator.device if generator is not None else sample.device
        noise = torch.randn(sample.shape, generator=generator, device=gen_device, dtype=dt).to(sample.device)
        if self.config.method == "ddpm":
            mean = float(self.posterior_mean_coef_x0[k]) * x0 + float(self.posterior_mean_coef_xt[k]) * sample
            var = float(self.posterior_variance[k])
            prev = mean + math.sqrt(var) * noise
        else:
            ab, ab_prev = float(self.respaced_alphas_cumprod[k]), float(self.respaced_alphas_cumprod_prev[k])
            eps = (sample - math.sqrt(ab) * x0) / math.sqrt(1.0 - ab)
            sigma = self.config.ddim_eta * math.sqrt((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev))
            prev = math.sqrt(ab_prev) * x0 + math.sqrt(max(1 - ab_prev - sigma ** 2, 0.0)) * eps + sigma * noise
        return SchedulerOutput(prev_sample=prev, pred_original_sample=x0)
