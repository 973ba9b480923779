"""A memory task for recurrent PPO: a cue seen at an episode's first step, then hidden, decides
which action pays at its last step. A memoryless policy cannot beat 50 %; one with memory can
reach 100 %.

It offers the part of :class:`sim.env.SearchEnv`'s batched interface that
:class:`policy.train.ppo.PPOTrainer` uses (``n_envs``, ``n_uav``, ``obs_dim``, ``action_set``,
``layout``, ``reset``, ``step`` with auto-reset, ``state.uav_active``).

Observation per UAV (``layout``): ``cue`` (+1 or -1 at step 0, 0 after), ``clock`` (step /
length), ``noise`` (uniform in [-1, 1]), and ``peers``: ``M_PEERS`` slots of 8 values with a
random presence flag (random features, no information), so the peer encoder runs on masked
slots. Two actions; the last step of each ``length``-step episode pays +1 when the action is 1
for cue +1 or 0 for cue -1, else -1; every other step pays 0. ``success``: the team matched.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from sim.observation import M_PEERS, ObservationLayout

LAYOUT = ObservationLayout(version=0, names=("cue", "clock", "noise", "peers"), sizes=(1, 1, 1, 8 * M_PEERS))


@dataclass(frozen=True)
class _Actions:
    n: int = 2


class CueEnv:
    """``n_envs`` worlds of ``n_uav`` UAVs, each with its own cue (module docstring)."""

    def __init__(self, n_envs: int, n_uav: int = 2, length: int = 5, seed: int = 0) -> None:
        self.n_envs, self.n_uav, self.length = n_envs, n_uav, length
        self.layout = LAYOUT
        self.obs_dim = LAYOUT.dim
        self.action_set = _Actions()
        self.rng = np.random.default_rng(seed)
        self.state = SimpleNamespace(uav_active=np.ones((n_envs, n_uav), bool), step=np.zeros(n_envs, np.int32))
        self.cue = np.zeros((n_envs, n_uav))
        self.returns = np.zeros((n_envs, n_uav))

    def _new_cues(self, envs: np.ndarray) -> None:
        self.cue[envs] = self.rng.choice([-1.0, 1.0], size=(int(envs.sum()), self.n_uav))
        self.state.step[envs] = 0
        self.returns[envs] = 0.0

    def observe(self) -> np.ndarray:
        E, U = self.n_envs, self.n_uav
        obs = np.zeros((E, U, self.obs_dim), np.float32)
        first = (self.state.step == 0)[:, None]
        obs[..., 0] = np.where(first, self.cue, 0.0)
        obs[..., 1] = (self.state.step / self.length)[:, None]
        obs[..., 2] = self.rng.uniform(-1, 1, (E, U))
        slots = self.rng.uniform(-1, 1, (E, U, M_PEERS, 8)).astype(np.float32)
        present = self.rng.random((E, U, M_PEERS)) < 0.5
        slots[..., 7] = present
        obs[..., LAYOUT.slice("peers")] = (slots * present[..., None]).reshape(E, U, -1)
        return obs

    def reset(self) -> np.ndarray:
        self._new_cues(np.ones(self.n_envs, bool))
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        last = self.state.step == self.length - 1
        right = (np.asarray(actions) == (self.cue > 0)).astype(np.float64)
        reward = np.where(last[:, None], 2.0 * right - 1.0, 0.0)
        self.returns += reward
        info: dict = {"active": self.state.uav_active.copy()}
        if last.any():
            info["episode"] = {"return": self.returns[last].mean(axis=1), "targets_found": right[last].mean(axis=1),
                               "success": right[last].all(axis=1).astype(float), "collisions": np.zeros(last.sum()),
                               "steps": np.full(last.sum(), self.length), "env_index": np.flatnonzero(last)}
        self.state.step += 1
        self._new_cues(last)
        return self.observe(), reward, last.copy(), np.zeros(self.n_envs, bool), info
