"""The pieces recurrent PPO adds to the memoryless one: the actor's spec from the env's
observation layout, the state reset at episode starts, and minibatches of whole sequences.

Shapes: E envs, U UAVs, H the recurrent state's length, T steps of a rollout chunk.
"""

from __future__ import annotations

import numpy as np
import torch

from policy.runtime.spec import MEMORIES, NetworkSpec
from policy.train.recurrent import recurrent_spec
from sim.env import SearchEnv

__all__ = ["MEMORIES", "env_minibatches", "recurrent_spec_for", "reset_where"]

#: the observation part the peer encoder pools over (:func:`sim.observation.observation_layout`)
PEER_PART = "peers"


def recurrent_spec_for(env: SearchEnv, hidden: tuple[int, ...]) -> NetworkSpec:
    """The GRU actor's spec for ``env``'s observation layout: its peer part, cut into
    ``sim.observation.M_PEERS`` slots (a layout with more slots changes that constant only)."""
    from sim.observation import M_PEERS

    part = env.layout.slice(PEER_PART)
    width = part.stop - part.start
    if width % M_PEERS:
        raise ValueError(f"observation part {PEER_PART!r} of {width} values is not {M_PEERS} equal slots")
    return recurrent_spec(obs_dim=env.obs_dim, n_agents=env.n_uav, n_actions=env.action_set.n, hidden=hidden,
                          peer_offset=part.start, peer_slots=M_PEERS, peer_features=width // M_PEERS)


def reset_where(state: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """state (E, U, H) with the rows where ``starts`` (E, U) is True set to 0 (a new array)."""
    return np.where(starts[..., None], np.float32(0.0), state).astype(np.float32)


def env_minibatches(n_envs: int, minibatches: int, generator: torch.Generator) -> list[torch.Tensor]:
    """A shuffled split of the env indices 0..n_envs-1 into ``min(minibatches, n_envs)`` sets of
    equal size (a remainder of fewer than that many envs is left out of this epoch, as the
    memoryless update leaves out its remainder rows)."""
    count = max(1, min(minibatches, n_envs))
    size = n_envs // count
    order = torch.randperm(n_envs, generator=generator)
    return [order[i * size:(i + 1) * size] for i in range(count)]
