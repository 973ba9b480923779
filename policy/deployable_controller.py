"""Any :class:`~policy.runtime.contract.DeployablePolicy` (an ONNX model, a Python policy) as a
:class:`policy.baselines.base.Controller`, so ``swarmsearch eval`` runs it on the same paired,
seeded episodes as the baselines and the ``.npz`` policies.

One decision per (world, UAV) per step through the contract's ``act``, each UAV carrying its own
recurrent state (zeros at every ``reset``); sampled actions draw from a Generator re-seeded
from ``seed`` at every ``reset``, so sampled evaluations repeat. A policy whose contract names an
``advisor`` flies with it beside it, as the ``.npz`` policies do
(:class:`policy.policy_controller.RuntimeController`), and one whose contract says
``peer_pool`` reads the pooled peers before it (:mod:`sim.peer_pool`). Torch-free.
"""

from __future__ import annotations

import numpy as np

from policy.advice import Advice, advice_for, flown_observation
from policy.runtime.contract import DeployablePolicy
from sim.env import SearchEnv


class DeployableController:
    """Drives every UAV of a batched env with one :class:`DeployablePolicy`."""

    def __init__(self, policy: DeployablePolicy, greedy: bool = True, seed: int = 0) -> None:
        self.policy = policy
        self.greedy = greedy
        self.seed = seed
        self._resets = 0
        self._rng = np.random.default_rng(seed)
        self._state: np.ndarray | None = None
        self._advice: Advice | None = None

    def reset(self, env: SearchEnv) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, self._resets]))
        self._resets += 1
        first = self.policy.initial_state()
        self._state = np.broadcast_to(first, (env.n_envs, env.n_uav, first.shape[0])).copy()
        self._advice = advice_for(self.policy.contract.advisor, env, self.seed)

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        """obs (E, U, D) -> (E, U) int64 actions, or (E, U, 3) float32 velocities."""
        if self._state is None:
            self.reset(env)
        assert self._state is not None
        obs = flown_observation(env, obs, self.policy.contract.peer_pool, self._advice)
        n_envs, n_uav = obs.shape[:2]
        actions = []
        for e in range(n_envs):
            for u in range(n_uav):
                action, self._state[e, u] = self.policy.act(obs[e, u], self._state[e, u], agent_index=u,
                                                            greedy=self.greedy, rng=self._rng)
                actions.append(np.asarray(action))
        return np.stack(actions).reshape(n_envs, n_uav, *actions[0].shape)
