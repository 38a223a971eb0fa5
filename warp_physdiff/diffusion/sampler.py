"""The reverse diffusion loop, with a hook on the x0 prediction at chosen steps.

PhysDiff's physics projection plugs in as ``x0_hook(x0, step_index, t) -> x0``: at the steps in
``hook_steps`` the model's x0 prediction is handed to the hook and whatever it returns is what the
scheduler steps from. This module knows nothing about what the hook does.
"""

from __future__ import annotations

from typing import Callable, Iterable

import torch
from tqdm.auto import tqdm

from .denoiser import Condition, lengths_to_mask
from .scheduler import DiffusionScheduler

__all__ = ["X0Hook", "sample_loop"]

X0Hook = Callable[[torch.Tensor, int, int], torch.Tensor]
"""``x0_hook(x0 (B, T, D), step_index, t) -> x0 (B, T, D)``; step_index counts 0..K-1 in sampling
order, t is the training-chain timestep of that step."""


@torch.no_grad()
def sample_loop(
    model: Callable[..., torch.Tensor],
    scheduler: DiffusionScheduler,
    cond: Condition,
    lengths: torch.Tensor,
    *,
    num_frames: int | None = None,
    num_inference_steps: int | None = None,
    x0_hook: X0Hook | None = None,
    hook_steps: Iterable[int] | None = None,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    progress: bool = True,
) -> torch.Tensor:
    """Sample x0 (in the model's normalised feature space) from pure noise.

    Args:
        model: ``model(x, timesteps, cond, mask) -> x0`` (a denoiser, or one wrapped in guidance);
            must have a ``config`` with ``feature_dim`` and ``max_frames``.
        scheduler: the :class:`DiffusionScheduler`; respaced here when ``num_inference_steps`` is given.
        cond: the batch's :class:`Condition`.
        lengths: (B,) frames per sample, each in [1, max_frames].
        num_frames: padded length T of the batch (default: the longest of ``lengths``).
        num_inference_steps: sampling steps (default: the scheduler's current respacing).
        x0_hook: called on the x0 prediction at the steps in ``hook_steps``.
        hook_steps: step indices (0 = first, noisiest step) at which to call ``x0_hook``
            (default: every step when a hook is given).
        generator: torch generator for the initial noise and every step's noise.
        device: device of the samples.
        progress: show a tqdm bar.

    Returns:
        (B, T, D) sampled x0; frames at or past each sample's length are unspecified (zeroed).
    """
    cfg = model.config
    lengths = torch.as_tensor(lengths, device=device).long()
    if lengths.ndim != 1 or lengths.numel() == 0:
        raise ValueError(f"lengths: expected a non-empty (B,) integer tensor, got shape {tuple(lengths.shape)}")
    if int(lengths.min()) <= 0 or int(lengths.max()) > cfg.max_frames:
        raise ValueError(f"lengths: expected frame counts in [1, {cfg.max_frames}], got "
                         f"[{int(lengths.min())}, {int(lengths.max())}]")
    T = int(lengths.max()) if num_frames is None else int(num_frames)
    if not (int(lengths.max()) <= T <= cfg.max_frames):
        raise ValueError(f"num_frames: expected {int(lengths.max())} to {cfg.max_frames}, got {T}")
    if num_inference_steps is not None:
        scheduler.set_timesteps(num_inference_steps)
    K = scheduler.num_inference_steps
    hook_set = set(range(K)) if hook_steps is None else {int(s) for s in hook_steps}
    if x0_hook is not None and any(s < 0 or s >= K for s in hook_set):
        raise ValueError(f"hook_steps: expected step indices in [0, {K}), got {sorted(hook_set)}")

    B = lengths.shape[0]
    mask = lengths_to_mask(lengths, T)
    gen_device = generator.device if generator is not None else device
    x = torch.randn((B, T, cfg.feature_dim), generator=generator, device=gen_device).to(device)
    for i, t in enumerate(tqdm(scheduler.timesteps.tolist(), desc="diffusion", disable=not progress)):
        timesteps = torch.full((B,), t, dtype=torch.long, device=device)
        x0 = model(x, timesteps, cond, mask).float()
        x0 = x0 * mask[..., None]
        if x0_hook is not None and i in hook_set:
            x0 = x0_hook(x0, i, t)
            if x0.shape != x.shape:
                raise ValueError(f"x0_hook: returned shape {tuple(x0.shape)}, expected {tuple(x.shape)}")
        x = scheduler.step(x0, t, x, generator=generator).prev_sample
    return x * mask[..., None]
