"""Running mean and variance of observations (Welford / Chan's parallel update).

The fast trainer normalises each observation feature as ``clip((o - mean) / std, -clip, clip)``
with statistics gathered during training; the frozen statistics travel in the policy artifact
so the runtime applies exactly the same transform.
"""

from __future__ import annotations

import numpy as np

DEFAULT_CLIP = 5.0
DEFAULT_EPS = 1e-8


class RunningMeanStd:
    """Per-feature running statistics over batches of shape (..., dim)."""

    def __init__(self, dim: int, clip: float = DEFAULT_CLIP, eps: float = DEFAULT_EPS) -> None:
        self.mean = np.zeros(dim, dtype=np.float64)
        self.var = np.ones(dim, dtype=np.float64)
        self.count = 1e-4
        self.clip = clip
        self.eps = eps

    def update(self, batch: np.ndarray) -> None:
        """Fold a batch (..., dim) into the statistics."""
        flat = np.asarray(batch, dtype=np.float64).reshape(-1, self.mean.shape[0])
        self.merge(flat.mean(axis=0), flat.var(axis=0), flat.shape[0])

    def merge(self, b_mean: np.ndarray, b_var: np.ndarray, b_count: float) -> None:
        """Fold in the statistics of ``b_count`` samples with per-feature mean and (population)
        variance ``b_mean``, ``b_var`` (Chan's parallel update): the same as updating with those
        samples. Ray's rollout workers report their samples so (:mod:`policy.train.ray_rollout`)."""
        if b_count <= 0:
            return
        delta = b_mean - self.mean
        total = self.count + b_count
        self.mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        self.var = m2 / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var + self.eps)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """(..., dim) -> float32 normalised and clipped."""
        return normalize(obs, self.mean, self.std, self.clip)

    def state_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count,
                "clip": self.clip, "eps": self.eps}

    def load_state_dict(self, state: dict) -> None:
        self.mean = np.asarray(state["mean"], dtype=np.float64)
        self.var = np.asarray(state["var"], dtype=np.float64)
        self.count = float(state["count"])
        self.clip = float(state["clip"])
        self.eps = float(state["eps"])


def normalize(obs: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float) -> np.ndarray:
    """clip((obs - mean) / std, -clip, clip) as float32; obs (..., dim), mean and std (dim,)."""
    out = (np.asarray(obs, dtype=np.float64) - mean) / std
    return np.clip(out, -clip, clip).astype(np.float32)
