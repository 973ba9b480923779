"""``random``: uniform random actions from a seeded Generator (the floor every policy must beat)."""

from __future__ import annotations

import numpy as np

from sim.env import SearchEnv


class RandomController:
    """Discrete: each action index uniform. Continuous: a uniform random direction at full speed."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._resets = 0

    def reset(self, env: SearchEnv) -> None:
        """A Generator of its own per batch, from the seed and the count of resets (as the trained
        policies' controllers): batch ``b`` draws the same whichever batches ran before it."""
        del env
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, self._resets]))
        self._resets += 1

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        E, U = env.n_envs, env.n_uav
        if env.action_set.is_discrete:
            return self.rng.integers(0, env.action_set.n, size=(E, U), dtype=np.int64)
        direction = self.rng.standard_normal((E, U, 3))
        direction /= np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
        return direction * env.scenario.uav.speed
