"""Act with a trained policy using numpy alone (no torch): what agent processes use.

>>> rt = PolicyRuntime.from_file("paper")             # a shipped name or a .npz path
>>> actions = rt.act(obs)                             # obs (E, U, D) -> (E, U) int64
>>> a_i = rt.act(obs_i, agent_index=i)                # one UAV: obs (D,) -> () int64

The forward pass reproduces :class:`policy.train.network.PolicyNet`: normalise and clip the
observation with the artifact's statistics, append the one-hot agent index for shared
networks (or pick UAV i's own network for per-agent ones), tanh/relu MLP, then a softmax over
the discrete actions or the Gaussian mean for continuous ones (world units per step).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from policy.runtime.artifact import PolicyArtifact, load_artifact, resolve_policy_path
from policy.runtime.normalization import normalize


class PolicyRuntime:
    """A loaded policy: ``probabilities``/``logits`` and ``act``, for all UAVs or one."""

    def __init__(self, artifact: PolicyArtifact) -> None:
        self.artifact = artifact
        self.spec = artifact.spec
        n_layers = len(self.spec.hidden) + 1
        self._weights = [artifact.weights[f"layer{i}.weight"].astype(np.float64) for i in range(n_layers)]
        self._biases = [artifact.weights[f"layer{i}.bias"].astype(np.float64) for i in range(n_layers)]
        self._log_std = artifact.weights.get("log_std")
        self._act_fn = np.tanh if self.spec.activation == "tanh" else (lambda x: np.maximum(x, 0.0))

    @classmethod
    def from_file(cls, name_or_path: str | Path, **checks: Any) -> PolicyRuntime:
        """Load a shipped policy name or a .npz path; ``checks`` go to :func:`load_artifact`."""
        return cls(load_artifact(resolve_policy_path(name_or_path), **checks))

    @property
    def n_agents(self) -> int:
        return self.spec.n_agents

    @property
    def obs_dim(self) -> int:
        return self.spec.obs_dim

    @property
    def discrete(self) -> bool:
        return self.spec.n_actions is not None

    def _prepare(self, obs: np.ndarray, agent_index: int | None) -> tuple[np.ndarray, np.ndarray, tuple]:
        """-> (x (B, K, D) normalised, agent ids (K,), leading output shape)."""
        obs = np.asarray(obs)
        if obs.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"policy expects observations of {self.obs_dim} values, got shape {obs.shape}")
        if agent_index is None:
            if obs.ndim < 2 or obs.shape[-2] != self.n_agents:
                raise ValueError(f"policy expects obs of shape (..., {self.n_agents}, {self.obs_dim}), "
                                 f"got {obs.shape}; pass agent_index to act for one UAV")
            lead = obs.shape[:-1]
            ids = np.arange(self.n_agents)
            x = obs.reshape(-1, self.n_agents, self.obs_dim)
        else:
            if not 0 <= int(agent_index) < self.n_agents:
                raise ValueError(f"agent_index must lie in [0, {self.n_agents}), got {agent_index}")
            lead = obs.shape[:-1]
            ids = np.array([int(agent_index)])
            x = obs.reshape(-1, 1, self.obs_dim)
        x = normalize(x, self.artifact.obs_mean, self.artifact.obs_std, self.artifact.obs_clip)
        return x.astype(np.float64), ids, lead

    def _forward(self, x: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """(B, K, D) normalised obs of agents ``ids`` -> (B, K, out) network output."""
        if self.spec.uses_agent_index:
            eye = np.eye(self.n_agents)[ids]
            x = np.concatenate([x, np.broadcast_to(eye, (x.shape[0], *eye.shape))], axis=-1)
        last = len(self._weights) - 1
        for i, (weight, bias) in enumerate(zip(self._weights, self._biases, strict=True)):
            if weight.shape[0] == 1:
                x = x @ weight[0] + bias[0]
            else:
                x = np.einsum("bki,kio->bko", x, weight[ids]) + bias[ids]
            if i < last:
                x = self._act_fn(x)
        return x

    def logits(self, obs: np.ndarray, agent_index: int | None = None) -> np.ndarray:
        """Raw network output: (..., n_actions) logits or (..., 3) Gaussian mean."""
        x, ids, lead = self._prepare(obs, agent_index)
        return self._forward(x, ids).reshape(*lead, self.spec.output_dim)

    def probabilities(self, obs: np.ndarray, agent_index: int | None = None) -> np.ndarray:
        """pi(a | o) for every discrete action, shape (..., n_actions), float64."""
        if not self.discrete:
            raise ValueError("a continuous policy has no action probabilities; use logits() for the mean")
        z = self.logits(obs, agent_index)
        z = np.exp(z - z.max(axis=-1, keepdims=True))
        return z / z.sum(axis=-1, keepdims=True)

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        """Actions: (...) int64 indices into the action set, or (..., 3) float32 velocities.

        greedy: the most probable action (or the mean); otherwise sample with ``rng``.
        """
        if not greedy and rng is None:
            raise ValueError("sampled actions need a numpy Generator: act(obs, greedy=False, rng=...)")
        if self.discrete:
            probs = self.probabilities(obs, agent_index)
            if greedy:
                return probs.argmax(axis=-1).astype(np.int64)
            u = rng.random(probs.shape[:-1] + (1,))
            idx = (np.cumsum(probs, axis=-1) < u).sum(axis=-1)
            return np.minimum(idx, probs.shape[-1] - 1).astype(np.int64)
        mean = self.logits(obs, agent_index)
        if greedy:
            return mean.astype(np.float32)
        stacks = self._log_std.shape[0]
        log_std = self._log_std[0] if stacks == 1 else (
            self._log_std if agent_index is None else self._log_std[int(agent_index)])
        return (mean + np.exp(log_std) * rng.standard_normal(mean.shape)).astype(np.float32)

    __call__ = act
