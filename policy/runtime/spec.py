"""The architecture of a policy network as plain data (no torch), shared by the torch
network, the artifact header and the numpy runtime.

Two families (``memory``):

* ``"none"``: today's memoryless MLP (:class:`policy.train.network.PolicyNet`), optionally one
  per UAV, optionally fed a one-hot agent index (so it is tied to ``n_agents``).
* ``"gru"``: the recurrent, team-size-independent actor
  (:class:`policy.train.recurrent.RecurrentPolicyNet`): a permutation-invariant peer encoder
  over the observation's ``peer_slots`` slots of ``peer_features`` values starting at
  ``peer_offset`` (a shared per-slot MLP of width ``peer_embed``, masked mean and max pooling
  over the slots whose present flag, the slot's last value, is set), an MLP encoder over the
  rest of the observation and the pooled peers, a GRU cell of ``memory_dim`` units, a linear
  head. No agent index: one set of weights for any team size. A later observation layout with
  more peer slots changes ``peer_slots`` only (no weight shape depends on it).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

ACTIVATIONS = ("tanh", "relu")
MEMORIES = ("none", "gru")


@dataclass(frozen=True)
class NetworkSpec:
    """Architecture of a policy network, stored in the artifact header.

    n_actions: number of discrete actions, or None for continuous 3-D velocity commands
    (a Gaussian with a state-independent log standard deviation).
    per_agent: one network per UAV (True) or one shared network (False).
    agent_index: append a one-hot agent index to the input (shared networks only).
    memory: ``"none"`` or ``"gru"`` (module docstring); the fields below are 0 for ``"none"``.
    memory_dim: GRU units, the length of the recurrent state each UAV carries.
    peer_offset, peer_slots, peer_features: where the per-peer slots lie in the observation.
    peer_embed: width of the per-slot peer encoder (pooled by mean and by max: 2 x peer_embed).
    """

    obs_dim: int
    n_agents: int
    n_actions: int | None
    hidden: tuple[int, ...] = (64, 64)
    per_agent: bool = False
    agent_index: bool = True
    activation: str = "tanh"
    memory: str = "none"
    memory_dim: int = 0
    peer_offset: int = 0
    peer_slots: int = 0
    peer_features: int = 0
    peer_embed: int = 0

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"network activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if self.memory not in MEMORIES:
            raise ValueError(f"network memory must be one of {MEMORIES}, got {self.memory!r}")
        if self.recurrent:
            if self.per_agent or self.agent_index:
                raise ValueError("a recurrent network is shared and takes no agent index")
            if self.memory_dim < 1 or self.peer_embed < 1 or self.peer_features < 2 or self.peer_slots < 1 \
                    or self.peer_offset < 0 or self.peer_offset + self.peer_width > self.obs_dim:
                raise ValueError(f"bad recurrent network spec: {self}")
        if self.obs_dim < 1 or self.n_agents < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"bad network spec: {self}")
        if self.n_actions is not None and self.n_actions < 2:
            raise ValueError(f"a discrete policy needs >= 2 actions, got {self.n_actions}")

    @property
    def recurrent(self) -> bool:
        return self.memory != "none"

    @property
    def state_dim(self) -> int:
        """Length of the recurrent state one UAV carries between decisions (0: memoryless)."""
        return self.memory_dim if self.recurrent else 0

    @property
    def team_size_independent(self) -> bool:
        """True when no weight or input depends on the team size (no agent index, shared)."""
        return not self.per_agent and not self.agent_index

    @property
    def peer_width(self) -> int:
        return self.peer_slots * self.peer_features

    @property
    def own_dim(self) -> int:
        """Observation values outside the peer slots (what the recurrent encoder reads directly)."""
        return self.obs_dim - self.peer_width

    @property
    def uses_agent_index(self) -> bool:
        return self.agent_index and not self.per_agent

    @property
    def input_dim(self) -> int:
        return self.obs_dim + (self.n_agents if self.uses_agent_index else 0)

    @property
    def output_dim(self) -> int:
        return 3 if self.n_actions is None else self.n_actions

    @property
    def n_stacks(self) -> int:
        return self.n_agents if self.per_agent else 1

    def array_shapes(self) -> dict[str, tuple[int, ...]]:
        """Name -> shape of every parameter array the network exports (see network.export_arrays
        and recurrent.export_recurrent_arrays)."""
        if self.recurrent:
            return self._recurrent_shapes()
        sizes = [self.input_dim, *self.hidden, self.output_dim]
        shapes: dict[str, tuple[int, ...]] = {}
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            shapes[f"layer{i}.weight"] = (self.n_stacks, fan_in, fan_out)
            shapes[f"layer{i}.bias"] = (self.n_stacks, fan_out)
        if self.n_actions is None:
            shapes["log_std"] = (self.n_stacks, 3)
        return shapes

    def _recurrent_shapes(self) -> dict[str, tuple[int, ...]]:
        shapes: dict[str, tuple[int, ...]] = {"peer.weight": (self.peer_features, self.peer_embed),
                                              "peer.bias": (self.peer_embed,)}
        sizes = [self.own_dim + 2 * self.peer_embed, *self.hidden]
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            shapes[f"enc{i}.weight"] = (fan_in, fan_out)
            shapes[f"enc{i}.bias"] = (fan_out,)
        h = self.memory_dim
        shapes.update({"gru.weight_ih": (3 * h, self.hidden[-1]), "gru.weight_hh": (3 * h, h),
                       "gru.bias_ih": (3 * h,), "gru.bias_hh": (3 * h,),
                       "head.weight": (h, self.output_dim), "head.bias": (self.output_dim,)})
        if self.n_actions is None:
            shapes["log_std"] = (1, 3)
        return shapes

    def to_dict(self) -> dict:
        out = asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> NetworkSpec:
        known = {"obs_dim", "n_agents", "n_actions", "hidden", "per_agent", "agent_index", "activation", "memory",
                 "memory_dim", "peer_offset", "peer_slots", "peer_features", "peer_embed"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"network spec has unknown keys {unknown}")
        return cls(**{**data, "hidden": tuple(int(h) for h in data["hidden"])})
