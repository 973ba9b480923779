"""A trained policy as a :class:`policy.baselines.base.Controller`, so ``policy.evaluate``
runs it on the very same paired, seeded episodes as the baselines.

greedy: the most probable action per UAV (deployment's mode); sampled: actions drawn from the
policy's distribution with a Generator re-seeded from ``seed`` at every ``reset``, so sampled
evaluations repeat exactly. Torch-free.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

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

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        return self.runtime.act(obs, greedy=self.greedy, rng=self._rng)
