"""The architecture of a policy network as plain data (no torch), shared by the torch
network, the artifact header and the numpy runtime."""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

ACTIVATIONS = ("tanh", "relu")


@dataclass(frozen=True)
class NetworkSpec:
    """Architecture of a policy network, stored in the artifact header.

    n_actions: number of discrete actions, or None for continuous 3-D velocity commands
    (a Gaussian with a state-independent log standard deviation).
    per_agent: one network per UAV (True) or one shared network (False).
    agent_index: append a one-hot agent index to the input (shared networks only).
    """

    obs_dim: int
    n_agents: int
    n_actions: int | None
    hidden: tuple[int, ...] = (64, 64)
    per_agent: bool = False
    agent_index: bool = True
    activation: str = "tanh"

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"network activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if self.obs_dim < 1 or self.n_agents < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"bad network spec: {self}")
        if self.n_actions is not None and self.n_actions < 2:
            raise ValueError(f"a discrete policy needs >= 2 actions, got {self.n_actions}")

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
        """Name -> shape of every parameter array the network exports (see network.export_arrays)."""
        sizes = [self.input_dim, *self.hidden, self.output_dim]
        shapes: dict[str, tuple[int, ...]] = {}
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            shapes[f"layer{i}.weight"] = (self.n_stacks, fan_in, fan_out)
            shapes[f"layer{i}.bias"] = (self.n_stacks, fan_out)
        if self.n_actions is None:
            shapes["log_std"] = (self.n_stacks, 3)
        return shapes

    def to_dict(self) -> dict:
        out = asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> NetworkSpec:
        known = {"obs_dim", "n_agents", "n_actions", "hidden", "per_agent", "agent_index", "activation"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"network spec has unknown keys {unknown}")
        return cls(**{**data, "hidden": tuple(int(h) for h in data["hidden"])})
