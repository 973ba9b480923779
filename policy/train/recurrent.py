"""The recurrent, team-size-independent actor: peer pooling, an MLP encoder, a GRU cell, a head.

Observations arrive as ``(B, U, D)`` (one decision) or ``(T, B, U, D)`` (a rollout chunk);
the recurrent state is ``(B, U, H)`` with ``H = spec.memory_dim``. Per UAV and step:

1. peers: the ``spec.peer_slots`` slots of ``spec.peer_features`` values at ``spec.peer_offset``
   go through one shared linear + tanh layer (``peer_embed`` wide; tanh here and in the encoder is
   :func:`policy.train.activation.tanh`); the slots whose present flag
   (the slot's last value) is > 0.5 are pooled by their mean and their max, so the pooled
   ``2 * peer_embed`` values do not depend on the order of the slots (or their number: an empty
   slot adds nothing; with no peer both pools are 0);
2. encoder: the rest of the observation and the pooled peers through tanh/relu layers
   ``spec.hidden``;
3. memory: ``torch.nn.GRUCell`` (gates r, z, n in that order), the state zeroed where an episode
   starts;
4. head: linear, to logits (discrete) or the Gaussian mean (continuous, with a learned
   state-independent log standard deviation).

No one-hot agent index enters: every UAV of any team uses the same weights, so a policy trained
on N UAVs acts for any N. The numpy runtime (:mod:`policy.runtime.numpy_runtime`) reproduces
:meth:`RecurrentPolicyNet.step` to 1e-5 from :func:`export_recurrent_arrays`.
"""

from __future__ import annotations

import itertools
from typing import cast

import numpy as np
import torch
from torch import nn

from policy.runtime.spec import NetworkSpec
from policy.train.activation import activation_fn, tanh

__all__ = ["PEER_EMBED", "RecurrentPolicyNet", "export_recurrent_arrays", "import_recurrent_arrays",
           "recurrent_spec"]

#: width of the per-peer-slot encoder
PEER_EMBED = 16


def recurrent_spec(*, obs_dim: int, n_agents: int, n_actions: int | None, hidden: tuple[int, ...],
                   peer_offset: int, peer_slots: int, peer_features: int, memory_dim: int | None = None,
                   peer_embed: int = PEER_EMBED) -> NetworkSpec:
    """The :class:`NetworkSpec` of a GRU actor (``memory_dim`` defaults to ``hidden[-1]``);
    ``n_agents`` is the team size it was trained with, recorded only."""
    return NetworkSpec(obs_dim=obs_dim, n_agents=n_agents, n_actions=n_actions, hidden=tuple(hidden),
                       per_agent=False, agent_index=False, memory="gru",
                       memory_dim=int(memory_dim or hidden[-1]), peer_offset=peer_offset, peer_slots=peer_slots,
                       peer_features=peer_features, peer_embed=peer_embed)


def pool_peers(embedded: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """Masked mean and max over the slot axis: embedded (..., M, P), present (..., M) bool ->
    (..., 2P); both pools are 0 where no slot is present."""
    weight = present.to(embedded.dtype).unsqueeze(-1)
    count = weight.sum(dim=-2)
    mean = (embedded * weight).sum(dim=-2) / count.clamp_min(1.0)
    masked = torch.where(present.unsqueeze(-1), embedded, torch.full_like(embedded, -torch.inf))
    peak = torch.where(count > 0, masked.amax(dim=-2), torch.zeros_like(mean))
    return torch.cat([mean, peak], dim=-1)


class RecurrentPolicyNet(nn.Module):
    """pi(a | o_1..o_t) for every UAV, weights shared and independent of the team size."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        if not spec.recurrent:
            raise ValueError("RecurrentPolicyNet needs a spec with memory='gru'")
        self.spec = spec
        self.activation = activation_fn(spec.activation)
        self.peer = nn.Linear(spec.peer_features, spec.peer_embed)
        sizes = [spec.own_dim + 2 * spec.peer_embed, *spec.hidden]
        self.encoder = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(sizes))
        self.gru = nn.GRUCell(spec.hidden[-1], spec.memory_dim)
        self.head = nn.Linear(spec.memory_dim, spec.output_dim)
        for layer in (self.peer, *self.encoder):
            nn.init.orthogonal_(layer.weight, gain=np.sqrt(2.0))
            nn.init.zeros_(layer.bias)
        nn.init.orthogonal_(self.head.weight, gain=0.01)
        nn.init.zeros_(self.head.bias)
        if spec.n_actions is None:
            self.log_std = nn.Parameter(torch.full((1, 3), -0.5))

    def initial_state(self, batch: int, n_agents: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """(batch, n_agents, memory_dim) zeros."""
        return torch.zeros(batch, n_agents, self.spec.memory_dim, device=device)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., D) observations -> (..., hidden[-1]) encoder output (no memory)."""
        spec = self.spec
        if obs.shape[-1] != spec.obs_dim:
            raise ValueError(f"policy expects {spec.obs_dim} observation values, got shape {tuple(obs.shape)}")
        lo, hi = spec.peer_offset, spec.peer_offset + spec.peer_width
        slots = obs[..., lo:hi].reshape(*obs.shape[:-1], spec.peer_slots, spec.peer_features)
        pooled = pool_peers(tanh(self.peer(slots)), slots[..., -1] > 0.5)
        x = torch.cat([obs[..., :lo], obs[..., hi:], pooled], dim=-1)
        for layer in self.encoder:
            x = self.activation(layer(x))
        return x

    def step(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One decision: obs (B, U, D), state (B, U, H) -> (output (B, U, out), next state (B, U, H))."""
        features = self.encode(obs)
        batch = features.shape[:-1]
        new_state = self.gru(features.reshape(-1, features.shape[-1]), state.reshape(-1, self.spec.memory_dim))
        new_state = new_state.reshape(*batch, self.spec.memory_dim)
        return self.head(new_state), new_state

    def unroll(self, obs: torch.Tensor, state0: torch.Tensor, starts: torch.Tensor) -> torch.Tensor:
        """A chunk (truncated BPTT): obs (T, B, U, D), state0 (B, U, H) the state before step 0,
        starts (T, B, U) bool (an episode starts at that step: the state is zeroed before it)
        -> outputs (T, B, U, out). Gradients flow through the whole chunk."""
        features = self.encode(obs)
        keep = (~starts).to(features.dtype).unsqueeze(-1)
        state, outputs = state0, []
        flat = (-1, self.spec.memory_dim)
        # unbind, not features[t]: one backward node for the T steps, where T indexings would each
        # fill a zero gradient of the whole (T, B, U, H) chunk (a third of the update's time)
        for step_features, step_keep in zip(features.unbind(0), keep.unbind(0), strict=True):
            state = self.gru(step_features.reshape(-1, features.shape[-1]), (state * step_keep).reshape(flat))
            state = state.reshape(*features.shape[1:-1], self.spec.memory_dim)
            outputs.append(state)
        return self.head(torch.stack(outputs))

    def distribution_of(self, out: torch.Tensor) -> torch.distributions.Distribution:
        """The action distribution of network outputs (..., out); log_prob gives (...)."""
        if self.spec.n_actions is not None:
            return torch.distributions.Categorical(logits=out)
        std = torch.exp(self.log_std[0]).expand_as(out)
        return torch.distributions.Independent(torch.distributions.Normal(out, std), 1)


def _linear_layers(layers: nn.ModuleList) -> list[nn.Linear]:
    """The encoder's layers, which are all nn.Linear (built so in RecurrentPolicyNet.__init__)."""
    return cast("list[nn.Linear]", list(layers))


def export_recurrent_arrays(policy: RecurrentPolicyNet) -> dict[str, np.ndarray]:
    """The parameters as float32 arrays (names and shapes: ``NetworkSpec.array_shapes``); linear
    weights are stored (in, out), the GRU's as torch keeps them ((3H, in), gates r, z, n)."""
    def arr(t: torch.Tensor) -> np.ndarray:
        return t.detach().cpu().float().numpy().copy()

    out = {"peer.weight": arr(policy.peer.weight.T), "peer.bias": arr(policy.peer.bias)}
    for i, layer in enumerate(_linear_layers(policy.encoder)):
        out[f"enc{i}.weight"], out[f"enc{i}.bias"] = arr(layer.weight.T), arr(layer.bias)
    out.update({"gru.weight_ih": arr(policy.gru.weight_ih), "gru.weight_hh": arr(policy.gru.weight_hh),
                "gru.bias_ih": arr(policy.gru.bias_ih), "gru.bias_hh": arr(policy.gru.bias_hh),
                "head.weight": arr(policy.head.weight.T), "head.bias": arr(policy.head.bias)})
    if policy.spec.n_actions is None:
        out["log_std"] = arr(policy.log_std)
    return out


def import_recurrent_arrays(policy: RecurrentPolicyNet, arrays: dict) -> None:
    """Load arrays made by :func:`export_recurrent_arrays` into ``policy`` (shapes checked)."""
    expected = policy.spec.array_shapes()
    for name, shape in expected.items():
        if tuple(np.shape(arrays[name])) != shape:
            raise ValueError(f"{name}: shape {tuple(np.shape(arrays[name]))} != {shape}")
    params = {"peer.weight": (policy.peer.weight, True), "peer.bias": (policy.peer.bias, False),
              "gru.weight_ih": (policy.gru.weight_ih, False), "gru.weight_hh": (policy.gru.weight_hh, False),
              "gru.bias_ih": (policy.gru.bias_ih, False), "gru.bias_hh": (policy.gru.bias_hh, False),
              "head.weight": (policy.head.weight, True), "head.bias": (policy.head.bias, False)}
    for i, layer in enumerate(_linear_layers(policy.encoder)):
        params[f"enc{i}.weight"], params[f"enc{i}.bias"] = (layer.weight, True), (layer.bias, False)
    if policy.spec.n_actions is None:
        params["log_std"] = (policy.log_std, False)
    with torch.no_grad():
        for name, (param, transposed) in params.items():
            value = torch.as_tensor(np.asarray(arrays[name]))
            param.copy_(value.T if transposed else value)
