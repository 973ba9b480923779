"""Returns: the paper's discounted return (eq. 6), reward to go, and GAE.

All functions work on numpy arrays with time on the first axis: ``rewards`` has shape
``(T, ...)`` where ``...`` is any batch shape (for example ``(n_envs, n_uav)``), and every
other per-step array has the same shape. ``dones[t]`` is True when the episode ended *at*
step t (after its reward was received), so nothing flows back across it.
"""

from __future__ import annotations

import numpy as np


def discounted_return(rewards: np.ndarray, gamma: float, mask: np.ndarray | None = None) -> np.ndarray:
    """J = sum_{t=1}^{T} gamma^(t-1) r_t, eq. 6, over the first axis.

    rewards: (T, ...) rewards of one trajectory per batch element, step 1 first.
    mask: optional (T, ...) bool, False for steps after the trajectory ended (ignored).
    Returns (...) float64.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    discounts = gamma ** np.arange(rewards.shape[0], dtype=np.float64)
    discounts = discounts.reshape((-1,) + (1,) * (rewards.ndim - 1))
    weighted = rewards * discounts
    if mask is not None:
        weighted = np.where(mask, weighted, 0.0)
    return weighted.sum(axis=0)


def reward_to_go(rewards: np.ndarray, dones: np.ndarray, gamma: float,
                 last_values: np.ndarray | None = None) -> np.ndarray:
    """G_t = r_t + gamma * (1 - done_t) * G_{t+1}, computed backwards.

    rewards, dones: (T, ...). last_values: (...) estimate of the return after the last
    step (0 when omitted), used only where the last step is not done.
    Returns (T, ...) float64.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    not_done = 1.0 - np.asarray(dones, dtype=np.float64)
    out = np.empty_like(rewards)
    running = np.zeros(rewards.shape[1:]) if last_values is None else np.asarray(last_values, np.float64)
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * not_done[t] * running
        out[t] = running
    return out


def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_values: np.ndarray,
        gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation (Schulman et al. 2016).

    rewards, values, dones: (T, ...); values[t] = V(s_t). last_values: (...) V of the state
    after the last step. delta_t = r_t + gamma (1 - done_t) V_{t+1} - V_t and
    A_t = delta_t + gamma lam (1 - done_t) A_{t+1}.
    Returns (advantages, returns) each (T, ...) float64, with returns = advantages + values.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    not_done = 1.0 - np.asarray(dones, dtype=np.float64)
    advantages = np.empty_like(rewards)
    next_value = np.asarray(last_values, dtype=np.float64)
    running = np.zeros(rewards.shape[1:])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * not_done[t] * next_value - values[t]
        running = delta + gamma * lam * not_done[t] * running
        advantages[t] = running
        next_value = values[t]
    return advantages, advantages + values
