"""Act with a trained policy using numpy alone (no torch): what agent processes use.

>>> rt = PolicyRuntime.from_file("paper")             # a shipped name or a .npz path
>>> actions = rt.act(obs)                             # obs (E, U, D) -> (E, U) int64
>>> a_i = rt.act(obs_i, agent_index=i)                # one UAV: obs (D,) -> () int64

Recurrent (``memory = "gru"``) policies carry a state per UAV and fly any team size:

>>> state = rt.initial_state((E, U))                   # (E, U, H) float32 zeros
>>> actions, state = rt.step(obs, state, greedy=True)  # obs (E, U, D), any leading shape
>>> policy = NumpyPolicy(rt)                           # the contract (policy.runtime.contract)
>>> action, s = policy.act(obs_i, policy.initial_state(), agent_index=i)

The memoryless forward pass reproduces :class:`policy.train.network.PolicyNet`: normalise and
clip the observation with the artifact's statistics, append the one-hot agent index for shared
networks (or pick UAV i's own network for per-agent ones), tanh/relu MLP, then a softmax over
the discrete actions or the Gaussian mean for continuous ones (world units per step). The
recurrent one reproduces :meth:`policy.train.recurrent.RecurrentPolicyNet.step`: peer slots
through one tanh layer, masked mean and max pooling, the MLP encoder, the GRU cell
(``torch.nn.GRUCell``'s equations, gates r, z, n), a linear head.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from policy.runtime.artifact import PolicyArtifact, load_artifact, resolve_policy_path
from policy.runtime.contract import PolicyContract
from policy.runtime.normalization import normalize


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * x) + 1.0)


class _RecurrentForward:
    """The numpy twin of ``RecurrentPolicyNet.step`` over float64 arrays (module docstring)."""

    def __init__(self, artifact: PolicyArtifact, activation: Callable[[np.ndarray], np.ndarray]) -> None:
        spec, w = artifact.spec, {k: v.astype(np.float64) for k, v in artifact.weights.items()}
        self.spec, self.w, self.activation = spec, w, activation
        self.n_enc = len(spec.hidden)

    def __call__(self, x: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x (..., D) normalised, state (..., H) -> (output (..., out), next state (..., H))."""
        spec, w = self.spec, self.w
        lo, hi = spec.peer_offset, spec.peer_offset + spec.peer_width
        slots = x[..., lo:hi].reshape(*x.shape[:-1], spec.peer_slots, spec.peer_features)
        present = slots[..., -1] > 0.5
        embedded = np.tanh(slots @ w["peer.weight"] + w["peer.bias"])
        weight = present[..., None].astype(np.float64)
        count = weight.sum(axis=-2)
        mean = (embedded * weight).sum(axis=-2) / np.maximum(count, 1.0)
        peak = np.where(present[..., None], embedded, -np.inf).max(axis=-2)
        peak = np.where(count > 0, peak, 0.0)
        h = np.concatenate([x[..., :lo], x[..., hi:], mean, peak], axis=-1)
        for i in range(self.n_enc):
            h = self.activation(h @ w[f"enc{i}.weight"] + w[f"enc{i}.bias"])
        gi = h @ w["gru.weight_ih"].T + w["gru.bias_ih"]
        gh = state @ w["gru.weight_hh"].T + w["gru.bias_hh"]
        n_units = spec.memory_dim
        r = _sigmoid(gi[..., :n_units] + gh[..., :n_units])
        z = _sigmoid(gi[..., n_units:2 * n_units] + gh[..., n_units:2 * n_units])
        n = np.tanh(gi[..., 2 * n_units:] + r * gh[..., 2 * n_units:])
        new_state = (1.0 - z) * n + z * state
        return new_state @ w["head.weight"] + w["head.bias"], new_state


class PolicyRuntime:
    """A loaded policy: ``probabilities``/``logits`` and ``act``, for all UAVs or one."""

    def __init__(self, artifact: PolicyArtifact) -> None:
        self.artifact = artifact
        self.spec = artifact.spec
        self._act_fn = np.tanh if self.spec.activation == "tanh" else (lambda x: np.maximum(x, 0.0))
        self._log_std = artifact.weights.get("log_std")
        if self.spec.recurrent:
            self._recurrent: _RecurrentForward | None = _RecurrentForward(artifact, self._act_fn)
            return
        self._recurrent = None
        n_layers = len(self.spec.hidden) + 1
        self._weights = [artifact.weights[f"layer{i}.weight"].astype(np.float64) for i in range(n_layers)]
        self._biases = [artifact.weights[f"layer{i}.bias"].astype(np.float64) for i in range(n_layers)]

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

    @property
    def state_dim(self) -> int:
        """Length of the recurrent state per UAV (0: memoryless)."""
        return self.spec.state_dim

    @property
    def contract(self) -> PolicyContract:
        """What this policy declares (:class:`policy.runtime.contract.PolicyContract`)."""
        return PolicyContract(layout_version=self.artifact.layout_version, obs_dim=self.obs_dim,
                              action_set=self.artifact.action_set_name, n_actions=self.spec.n_actions,
                              n_agents=None if self.spec.team_size_independent else self.n_agents,
                              state_dim=self.state_dim, recommended_mode=self.artifact.recommended_mode,
                              advisor=self.artifact.advisor, peer_pool=self.artifact.peer_pool, source="npz")

    def initial_state(self, batch_shape: tuple[int, ...] = ()) -> np.ndarray:
        """(*batch_shape, state_dim) float32 zeros: the state at episode start."""
        return np.zeros((*batch_shape, self.state_dim), np.float32)

    def step(self, obs: np.ndarray, state: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
             agent_index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One decision for every row: obs (..., D), state (..., state_dim) float32 -> (actions as
        :meth:`act` gives them, next state (..., state_dim) float32).

        Recurrent policies take any leading shape (any team size; ``agent_index`` is ignored).
        Memoryless ones act as :meth:`act` does and return ``state`` unchanged.
        """
        if self._recurrent is None:
            return self.act(obs, greedy=greedy, rng=rng, agent_index=agent_index), np.asarray(state, np.float32)
        if not greedy and rng is None:
            raise ValueError("sampled actions need a numpy Generator: step(obs, state, greedy=False, rng=...)")
        obs, state = np.asarray(obs), np.asarray(state)
        if obs.shape[-1:] != (self.obs_dim,) or state.shape != (*obs.shape[:-1], self.state_dim):
            raise ValueError(f"policy expects obs (..., {self.obs_dim}) and state (..., {self.state_dim}) with the "
                             f"same leading shape, got {obs.shape} and {state.shape}")
        x = normalize(obs, self.artifact.obs_mean, self.artifact.obs_std, self.artifact.obs_clip).astype(np.float64)
        out, new_state = self._recurrent(x, state.astype(np.float64))
        return self._choose(out, greedy, rng, agent_index=None), new_state.astype(np.float32)

    def _prepare(self, obs: np.ndarray, agent_index: int | None) -> tuple[np.ndarray, np.ndarray, tuple]:
        """-> (x (B, K, D) normalised, agent ids (K,), leading output shape)."""
        obs = np.asarray(obs)
        if obs.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"policy expects observations of {self.obs_dim} values, got shape {obs.shape}")
        if self.spec.team_size_independent:  # one shared stack, no index: every row alike, any team size
            lead = obs.shape[:-1]
            return (normalize(obs.reshape(-1, 1, self.obs_dim), self.artifact.obs_mean, self.artifact.obs_std,
                              self.artifact.obs_clip).astype(np.float64), np.zeros(1, np.int64), lead)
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
        if self._recurrent is not None:
            raise ValueError("a recurrent policy acts with step(obs, state) (its output depends on its state)")
        x, ids, lead = self._prepare(obs, agent_index)
        return self._forward(x, ids).reshape(*lead, self.spec.output_dim)

    def probabilities(self, obs: np.ndarray, agent_index: int | None = None) -> np.ndarray:
        """pi(a | o) for every discrete action, shape (..., n_actions), float64."""
        if not self.discrete:
            raise ValueError("a continuous policy has no action probabilities; use logits() for the mean")
        return _softmax(self.logits(obs, agent_index))

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        """Actions: (...) int64 indices into the action set, or (..., 3) float32 velocities.

        greedy: the most probable action (or the mean); otherwise sample with ``rng``.
        """
        if not greedy and rng is None:
            raise ValueError("sampled actions need a numpy Generator: act(obs, greedy=False, rng=...)")
        return self._choose(self.logits(obs, agent_index), greedy, rng, agent_index)

    def _choose(self, out: np.ndarray, greedy: bool, rng: np.random.Generator | None,
                agent_index: int | None) -> np.ndarray:
        """Network outputs (..., out) -> actions: argmax / inverse-CDF sample of the softmax, or
        the Gaussian mean / a sample around it."""
        if self.discrete:
            probs = _softmax(out)
            if greedy:
                return probs.argmax(axis=-1).astype(np.int64)
            assert rng is not None  # act() refuses sampled actions without a Generator
            u = rng.random(probs.shape[:-1] + (1,))
            idx = (np.cumsum(probs, axis=-1) < u).sum(axis=-1)
            return np.minimum(idx, probs.shape[-1] - 1).astype(np.int64)
        mean = out
        if greedy:
            return mean.astype(np.float32)
        assert rng is not None and self._log_std is not None  # act() checks rng; continuous nets carry log_std
        stacks = self._log_std.shape[0]
        log_std = self._log_std[0] if stacks == 1 else (
            self._log_std if agent_index is None else self._log_std[int(agent_index)])
        return (mean + np.exp(log_std) * rng.standard_normal(mean.shape)).astype(np.float32)

    __call__ = act


def _softmax(z: np.ndarray) -> np.ndarray:
    z = np.exp(z - z.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


class NumpyPolicy:
    """A :class:`PolicyRuntime` behind the policy contract (:class:`policy.runtime.contract.DeployablePolicy`):
    one UAV's decision ``act(obs (D,), state (state_dim,), agent_index=i) -> (action, next state)``."""

    def __init__(self, runtime: PolicyRuntime) -> None:
        self.runtime = runtime
        self.contract = runtime.contract

    def initial_state(self) -> np.ndarray:
        return self.runtime.initial_state()

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.runtime.step(obs, state, greedy=greedy, rng=rng, agent_index=agent_index)
