"""``noisy-lawnmower``: the lawnmower, with a uniformly random action instead of its own on a
small share of the decisions (each UAV, each step, independently; seeded).

Why it is a baseline: on ``evasive`` the targets flee a predictable sweep, and a sweep that
sometimes deviates at random finds all of them more often than the deterministic one (seed 0,
1000 paired episodes: 21.4 % at 1.1 % random decisions, 21.9 % at 2.2 %, against the
lawnmower's 16.4 %). It is the control that showed the advised policies' gain on ``evasive`` to
be their sampling noise (README, "Learned policies in the dynamic worlds"), so it is a mark a
learned policy must beat. The random draws restart per batch from the seed, as ``random``'s do.
"""

from __future__ import annotations

import numpy as np

from policy.baselines.lawnmower import Lawnmower
from policy.baselines.random_baseline import RandomController
from sim.env import SearchEnv

#: Share of the decisions flown at random by default: the advised ``evasive`` policy's rate of
#: leaving its advice, doubled (the better of the two rates measured).
DEFAULT_DEVIATION_RATE = 0.02


class NoisyLawnmower:
    """The lawnmower's actions (E, U), each replaced by ``random``'s with probability ``rate``."""

    def __init__(self, seed: int = 0, rate: float = DEFAULT_DEVIATION_RATE) -> None:
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"deviation rate must lie in [0, 1], got {rate}")
        self.rate = float(rate)
        self.sweep = Lawnmower()
        self.noise = RandomController(seed)

    def reset(self, env: SearchEnv) -> None:
        self.sweep.reset(env)
        self.noise.reset(env)

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        planned = np.asarray(self.sweep.act(env, obs))
        random = self.noise.act(env, obs)
        deviate = self.noise.rng.random((env.n_envs, env.n_uav)) < self.rate
        if planned.ndim == 3:  # continuous: (E, U, 3) velocities
            deviate = deviate[..., None]
        return np.where(deviate, random, planned)
