"""The search task as a Gymnasium vector env for single-agent trainers with shared parameters.

:class:`SearchVectorEnv` flattens the batched :class:`~sim.env.SearchEnv` (``n_worlds`` worlds
of U UAVs each) into ``num_envs = n_worlds * U`` sub-envs: sub-env ``k`` is UAV ``k % U`` of
world ``k // U``. A trainer that treats the sub-envs as independent copies of one task (PPO in
Stable-Baselines3, CleanRL, ...) then learns one policy for every UAV: parameter sharing, the
way the shipped policies are trained. The multi-agent view of the same task is
:class:`sim.pettingzoo_env.SearchParallelEnv` (one world, agents ``uav_i``).

- ``single_observation_space``: ``Box(-inf, inf, (obs_dim,), float32)``, the observation of
  :mod:`sim.observation` (world units, not normalised); ``observation_space`` is it batched,
  ``(num_envs, obs_dim)``.
- ``single_action_space``: ``Discrete(n)`` for ``paper5`` / ``axis6+hover``, ``Box(-speed, speed,
  (3,), float32)`` world units per step for ``continuous``.
- ``step(actions (num_envs,) or (num_envs, 3))`` -> obs, rewards (num_envs,) float32 (eq. 19 per
  UAV), terminations and truncations (num_envs,) bool (a world's end ends all its UAVs: every
  target found or every UAV down; ``max_steps``), infos ``{"episode": ...}`` with the metrics
  of worlds that ended (:mod:`sim.metrics`, as SearchEnv gives them).
- Autoreset: ``SAME_STEP``: a world that ended is reset in the same step and the returned obs are
  the next episode's first ones. The final observations are not returned (``infos`` has no
  ``final_obs``): bootstrapping on truncation is not possible from this env.
- ``reset(seed=...)`` reseeds the env's one Generator: the same seed and actions repeat exactly.

Registered as ``swarmsearch/Search-v0``::

    envs = gymnasium.make_vec("swarmsearch/Search-v0", num_envs=16, vectorization_mode="vector_entry_point",
                              scenario="paper")              # 16 = 4 worlds x 4 UAVs

Gymnasium is imported here only (the dev extra).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from sim.env import SearchEnv
from sim.scenario import Scenario, load_scenario

ENV_ID = "swarmsearch/Search-v0"


class SearchVectorEnv(VectorEnv):
    """The search task, one sub-env per (world, UAV) (see the module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(self, scenario: Scenario | str = "paper", n_worlds: int = 1, seed: int = 0, *,
                 backend: str = "auto", ablate_avoidance: bool = False) -> None:
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.search_env = SearchEnv(self.scenario, n_envs=n_worlds, seed=seed, autoreset=True, backend=backend,
                                    ablate_avoidance=ablate_avoidance)
        self.n_worlds, self.n_uav = self.search_env.n_envs, self.search_env.n_uav
        self.num_envs = self.n_worlds * self.n_uav
        action_set = self.search_env.action_set
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.search_env.obs_dim,), np.float32)
        if action_set.is_discrete:
            assert action_set.n is not None
            self.single_action_space: spaces.Space[Any] = spaces.Discrete(action_set.n)
        else:
            speed = self.scenario.uav.speed
            self.single_action_space = spaces.Box(-speed, speed, (3,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, np.float32).reshape(self.num_envs, -1)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Every world afresh; obs (num_envs, obs_dim). ``options`` are accepted and unused."""
        del options
        return self._flat(self.search_env.reset(seed=seed)), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every world (module docstring for the shapes)."""
        shape = (self.n_worlds, self.n_uav) + (() if self.search_env.action_set.is_discrete else (3,))
        obs, reward, terminated, truncated, info = self.search_env.step(np.asarray(actions).reshape(shape))
        infos = {"episode": info["episode"]} if "episode" in info else {}
        return (self._flat(obs), np.asarray(reward, np.float32).reshape(self.num_envs),
                np.repeat(np.asarray(terminated, bool), self.n_uav), np.repeat(np.asarray(truncated, bool), self.n_uav),
                infos)


def make_search_vector_env(num_envs: int, scenario: Scenario | str = "paper", seed: int = 0,
                           **kwargs: Any) -> SearchVectorEnv:
    """Gymnasium's ``vector_entry_point``: ``num_envs`` sub-envs (a multiple of the UAV count)."""
    loaded = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if num_envs % loaded.n_uav:
        raise ValueError(f"num_envs must be a multiple of the {loaded.n_uav} UAVs of scenario '{loaded.name}' "
                         f"(one sub-env per UAV of each world), got {num_envs}")
    return SearchVectorEnv(loaded, n_worlds=num_envs // loaded.n_uav, seed=seed, **kwargs)


def register() -> None:
    """Register :data:`ENV_ID` (idempotent; done on import)."""
    if ENV_ID not in gymnasium.registry:
        # gymnasium's VectorEnvCreator protocol declares keyword arguments only; gymnasium.make_vec calls
        # the entry point with num_envs as a keyword, which make_search_vector_env takes
        gymnasium.register(id=ENV_ID, vector_entry_point=make_search_vector_env)  # type: ignore[arg-type]


register()
