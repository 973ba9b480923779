"""Losses: the paper's eq. 20, PPO's clipped surrogate, imitation, the value loss and the entropy bonus.

Shapes: every argument is a tensor of one value per sample (any matching shape). ``mask``
(same shape, bool or 0/1) drops samples that carry no decision, for example a UAV that
crashed earlier in the episode.

``count`` (optional): the number of samples to divide by instead of the kept samples' own
count. A minibatch evaluated in chunks passes each chunk its whole minibatch's count, so the
chunks' losses sum to the minibatch's mean and their gradients to its gradient.
"""

from __future__ import annotations

import torch

Count = torch.Tensor | float | None


def _masked_mean(x: torch.Tensor, mask: torch.Tensor | None, count: Count = None) -> torch.Tensor:
    if mask is None:
        return x.mean() if count is None else x.sum() / count
    total = torch.where(mask.bool(), x, torch.zeros((), dtype=x.dtype, device=x.device)).sum()
    if count is None:
        count = mask.sum().to(x.dtype).clamp_min(1.0)
    return total / count


def paper_loss(returns_J: torch.Tensor, trajectory_log_prob: torch.Tensor,
               reduction: str = "sum") -> torch.Tensor:
    """Eq. 20: Loss = - sum_k J(tau_k) log p(tau_k | theta).

    returns_J: (K,) discounted return of each trajectory (eq. 6), treated as a constant.
    trajectory_log_prob: (K,) sum over the trajectory's steps of log pi(a_t | s_t); the
    dynamics terms of eq. 9 do not depend on theta and drop out of the gradient.
    reduction: "sum" as written, or "mean" (eq. 20 divided by K).
    """
    terms = -returns_J.detach() * trajectory_log_prob
    if reduction == "sum":
        return terms.sum()
    if reduction == "mean":
        return terms.mean()
    raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")


def ppo_clip_loss(log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor,
                  clip: float, mask: torch.Tensor | None = None, count: Count = None) -> torch.Tensor:
    """PPO's clipped surrogate, negated: -mean(min(rho A, clip(rho, 1-c, 1+c) A))."""
    ratio = torch.exp(log_prob - old_log_prob.detach())
    adv = advantages.detach()
    surrogate = torch.minimum(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv)
    return _masked_mean(-surrogate, mask, count)


def imitation_loss(log_prob: torch.Tensor, mask: torch.Tensor | None = None, count: Count = None) -> torch.Tensor:
    """Behaviour cloning: -mean(log pi(a_expert | s)), the cross-entropy to the expert's actions
    (``log_prob`` of the actions the expert took)."""
    return _masked_mean(-log_prob, mask, count)


def value_loss(values: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor | None = None,
               count: Count = None) -> torch.Tensor:
    """0.5 * mean((V - target)^2)."""
    return _masked_mean(0.5 * (values - targets.detach()) ** 2, mask, count)


def entropy_bonus(entropy: torch.Tensor, mask: torch.Tensor | None = None, count: Count = None) -> torch.Tensor:
    """Mean policy entropy (to be *subtracted* from the loss with a coefficient)."""
    return _masked_mean(entropy, mask, count)
