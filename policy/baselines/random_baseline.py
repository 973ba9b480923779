"""``random``: uniform random actions from a seeded Generator (the floor every policy must beat)."""

from __future__ import annotations

import numpy as np

from sim.env import SearchEnv


class RandomController:
    """Discrete: each action index uniform. Continuous: a uniform random direction at full speed."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, env: SearchEnv) -> None:
        del env  # the Generator runs on across batches: each batch gets fresh draws

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        E, U = env.n_envs, env.n_uav
        if env.action_set.is_discrete:
            return self.rng.integers(0, env.action_set.n, size=(E, U), dtype=np.int64)
        direction = self.rng.standard_normal((E, U, 3))
        direction /= np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
        return direction * env.scenario.uav.speed
