"""PPO's pure functions: generalised advantage estimation and the losses.

Shapes follow the rollout storage: ``[T, B]`` (time, env) for per-step quantities and ``[B]``
for the value of the observation after the last step. No function changes its inputs.

Episode ends inside a rollout come in two kinds:

* **termination** (``terminated[t]``, a failure or a true end): nothing follows, the value of
  what comes after is 0;
* **truncation** (``truncated[t]``, a time limit): the episode was cut, so the return continues
  with the value of the observation the env reached, ``final_values[t]`` = V(final obs), which is
  not the observation returned by the step (the env has already reset that env).

The advantage recursion stops at either kind of end: a step's successor in the rollout belongs
to a new episode.
"""

from __future__ import annotations

import torch

__all__ = ["gae", "policy_loss", "value_loss"]


def gae(rewards: torch.Tensor, values: torch.Tensor, next_value: torch.Tensor, terminated: torch.Tensor,
        truncated: torch.Tensor, final_values: torch.Tensor, gamma: float = 0.99,
        lam: float = 0.95) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimates with termination and truncation.

    Args:
        rewards: ``[T, B]`` reward of step t.
        values: ``[T, B]`` V(obs_t), the observation the action of step t saw.
        next_value: ``[B]`` V(obs_T), the observation after the last step.
        terminated: ``[T, B]`` bool, the episode terminated at step t.
        truncated: ``[T, B]`` bool, the episode was truncated at step t (ignored where terminated).
        final_values: ``[T, B]`` V(final obs of step t); read only where truncated and not terminated.
        gamma: discount.
        lam: GAE lambda.

    Returns:
        ``(advantages [T, B], returns [T, B])`` with ``returns = advantages + values``:
        ``delta_t = r_t + gamma * V'_t - V(obs_t)`` where ``V'_t`` is ``V(obs_{t+1})`` while the
        episode goes on, ``final_values[t]`` at a truncation and 0 at a termination;
        ``A_t = delta_t + gamma * lam * (1 - end_t) * A_{t+1}``, ``end_t = terminated | truncated``.
    """
    if rewards.ndim != 2:
        raise ValueError(f"rewards: expected shape [T, B], got {tuple(rewards.shape)}")
    T, B = rewards.shape
    for name, x in (("values", values), ("terminated", terminated), ("truncated", truncated),
                    ("final_values", final_values)):
        if tuple(x.shape) != (T, B):
            raise ValueError(f"{name}: expected shape [T, B] = {(T, B)}, got {tuple(x.shape)}")
    if tuple(next_value.shape) != (B,):
        raise ValueError(f"next_value: expected shape [B] = ({B},), got {tuple(next_value.shape)}")
    trunc_b = truncated & ~terminated
    cont_b = ~(terminated | truncated)
    cont = cont_b.to(values.dtype)
    next_values = torch.cat([values[1:], next_value[None]], 0)
    # selected with where (not multiplied by 0/1) so values that are not read cannot leak in
    zero = torch.zeros((), dtype=values.dtype, device=values.device)
    bootstrap = torch.where(cont_b, next_values, torch.where(trunc_b, final_values, zero))
    deltas = rewards + gamma * bootstrap - values
    adv = torch.zeros_like(values)
    last = torch.zeros_like(next_value)
    for t in range(T - 1, -1, -1):
        last = deltas[t] + gamma * lam * cont[t] * last
        adv[t] = last
    return adv, adv + values


def policy_loss(new_log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor,
                clip: float = 0.2) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """PPO's clipped surrogate loss (to minimise), over samples of any shape ``[...]``.

    ``loss = -mean(min(ratio * A, clip(ratio, 1 - clip, 1 + clip) * A))`` with
    ``ratio = exp(new_log_prob - old_log_prob)``. Returns the loss and detached diagnostics:
    ``approx_kl`` (mean of ``(ratio - 1) - log ratio``) and ``clip_fraction``
    (share of samples with ``|ratio - 1| > clip``).
    """
    if new_log_prob.shape != old_log_prob.shape or new_log_prob.shape != advantages.shape:
        raise ValueError("new_log_prob, old_log_prob, advantages: expected equal shapes, got "
                         f"{tuple(new_log_prob.shape)}, {tuple(old_log_prob.shape)}, {tuple(advantages.shape)}")
    log_ratio = new_log_prob - old_log_prob
    ratio = log_ratio.exp()
    surr = torch.min(ratio * advantages, ratio.clamp(1.0 - clip, 1.0 + clip) * advantages)
    loss = -surr.mean()
    with torch.no_grad():
        info = {
            "approx_kl": ((ratio - 1.0) - log_ratio).mean(),
            "clip_fraction": ((ratio - 1.0).abs() > clip).to(ratio.dtype).mean(),
        }
    return loss, info


def value_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """``0.5 * mean((values - returns)^2)`` over samples of any shape ``[...]``."""
    if values.shape != returns.shape:
        raise ValueError(f"values, returns: expected equal shapes, got {tuple(values.shape)}, {tuple(returns.shape)}")
    return 0.5 * ((values - returns) ** 2).mean()
