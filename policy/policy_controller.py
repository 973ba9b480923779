"""A trained policy as a :class:`policy.baselines.base.Controller`, so ``policy.evaluate``
runs it on the very same paired, seeded episodes as the baselines.

greedy: the most probable action per UAV (deployment's mode); sampled: actions drawn from the
policy's distribution with a Generator re-seeded from ``seed`` at every ``reset``, so sampled
evaluations repeat exactly. Torch-free.

Recurrent policies (``runtime.state_dim > 0``) carry one state per env and UAV, (E, U, H),
zeroed at ``reset`` and, before each decision, in every env whose episode has just started
(``env.state.step == 0``: a reset or an auto-reset), so no memory leaks from one episode into
the next.

A policy trained with an advisor (``runtime.advisor``, :mod:`policy.advice`) flies with that
baseline beside it: reset with the env, stepped once per decision, its actions appended to the
observation before the policy reads it; one trained with the peer pool (``contract.peer_pool``)
reads the team pooled over every received peer before the advice (:mod:`sim.peer_pool`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from policy.advice import Advice, advice_for, flown_observation
from policy.runtime.numpy_runtime import PolicyRuntime
from sim.env import SearchEnv
from sim.scenario import Scenario


class RuntimeController:
    """Drives every UAV of a batched env with a :class:`PolicyRuntime`."""

    def __init__(self, runtime: PolicyRuntime, greedy: bool = True, seed: int = 0) -> None:
        self.runtime = runtime
        self.greedy = greedy
        self.seed = seed
        self._resets = 0
        self._rng = np.random.default_rng(seed)
        self._state: np.ndarray | None = None
        self._advice: Advice | None = None

    @classmethod
    def from_file(cls, name_or_path: str | Path, scenario: Scenario, greedy: bool = True,
                  seed: int = 0) -> RuntimeController:
        """Load a shipped name or a .npz path, checked against ``scenario`` (layout, action set,
        UAV count; another scenario only warns)."""
        from sim.actions import action_set_for

        runtime = PolicyRuntime.from_file(name_or_path, scenario=scenario,
                                          action_set=action_set_for(scenario.uav.action_set))
        return cls(runtime, greedy=greedy, seed=seed)

    def reset(self, env: SearchEnv) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, self._resets]))
        self._resets += 1
        self._state = self.runtime.initial_state((env.n_envs, env.n_uav))
        self._advice = advice_for(self.runtime.contract.advisor, env, self.seed)

    @property
    def state(self) -> np.ndarray | None:
        """The recurrent state (E, U, H) the next decision starts from (None before ``reset``)."""
        return self._state

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        obs = flown_observation(env, obs, self.runtime.contract.peer_pool, self._advice)
        if self.runtime.state_dim == 0:
            return self.runtime.act(obs, greedy=self.greedy, rng=self._rng)
        return self.act_obs(obs, env.state.step == 0)

    def act_obs(self, obs: np.ndarray, episode_starts: np.ndarray) -> np.ndarray:
        """Actions for obs (E, U, D) (the advice already appended, for an advised policy), the
        state zeroed first where ``episode_starts`` (E,) is True."""
        if self._state is None or self._state.shape[:2] != obs.shape[:2]:
            self._state = self.runtime.initial_state(obs.shape[:2])
        if self.runtime.state_dim == 0:
            return self.runtime.act(obs, greedy=self.greedy, rng=self._rng)
        state = np.where(np.asarray(episode_starts)[:, None, None], np.float32(0.0), self._state)
        actions, self._state = self.runtime.step(obs, state, greedy=self.greedy, rng=self._rng)
        return actions

