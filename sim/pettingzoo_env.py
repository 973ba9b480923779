"""A PettingZoo ``ParallelEnv`` over one world of :class:`sim.env.SearchEnv`.

Agents are ``uav_0 .. uav_{U-1}`` (UAV i of the scenario). Each sees the shared observation
layout (:mod:`sim.observation`, ``Box(-inf, inf, (obs_dim,), float32)``) and acts in the
scenario's action set: ``Discrete(n)`` for ``paper5`` and ``axis6+hover``, or
``Box(-speed, speed, (3,), float32)`` world units per step for ``continuous`` (the env clips
the norm to the speed). Rewards are the per-UAV rewards of eq. 19.

Episode end: a UAV that crashes is terminated and leaves ``agents`` at once; when the team has
found every target (or every UAV crashed) all remaining agents are terminated, and at
``max_steps`` they are truncated. Infos carry ``crashed`` and, in the step that ends the
episode, the episode metrics (:mod:`sim.metrics`) under ``episode`` as Python scalars
(``steps_to_find_all`` is None when the team never found every target).

``reset(seed=...)`` reseeds the env's one Generator, so the same seed and actions repeat the
episode exactly. No rendering (``render_mode`` must be None). ``backend`` is the
:class:`~sim.env.SearchEnv` backend; the default picks the compiled one when numba imports (the
same results, several times faster for one world).

PettingZoo and Gymnasium are imported here only (the dev extra); nothing else in ``sim`` needs
them.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sim.env import SearchEnv
from sim.scenario import Scenario, load_scenario


class SearchParallelEnv(ParallelEnv):
    """The paper's search task for PettingZoo (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"name": "swarmsearch_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario: Scenario | str = "paper", *, seed: int = 0, ablate_avoidance: bool = False,
                 render_mode: str | None = None, backend: str = "auto") -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        self.render_mode = render_mode
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self._env = SearchEnv(self.scenario, n_envs=1, seed=seed, ablate_avoidance=ablate_avoidance,
                              autoreset=False, backend=backend)
        self.possible_agents = [f"uav_{i}" for i in range(self._env.n_uav)]
        self.agent_name_mapping = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        dim = self._env.obs_dim
        speed = self.scenario.uav.speed
        action_set = self._env.action_set
        self._observation_spaces = {a: spaces.Box(-np.inf, np.inf, (dim,), np.float32) for a in self.possible_agents}
        if action_set.is_discrete:
            assert action_set.n is not None
            self._action_spaces: dict[str, spaces.Space[Any]] = {
                a: spaces.Discrete(action_set.n) for a in self.possible_agents}
        else:
            self._action_spaces = {a: spaces.Box(-speed, speed, (3,), np.float32) for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self._action_spaces[agent]

    @property
    def search_env(self) -> SearchEnv:
        """The underlying one-world :class:`SearchEnv` (read only)."""
        return self._env

    def reset(self, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` reseeds the env's Generator. ``options`` are accepted and
        unused."""
        del options
        obs = self._env.reset(seed=seed)[0]
        self.agents = list(self.possible_agents)
        return ({a: obs[i] for i, a in enumerate(self.agents)},
                {a: {"crashed": False} for a in self.agents})

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool],
                                                      dict[str, bool], dict[str, dict[str, Any]]]:
        """One step of every live agent; ``actions`` must hold exactly the live agents."""
        if not self.agents:
            raise ValueError("the episode has ended (no live agents): call reset()")
        unknown = sorted(set(actions) - set(self.agents))
        missing = [a for a in self.agents if a not in actions]
        if unknown or missing:
            raise ValueError(f"actions must name exactly the live agents {self.agents}: "
                             f"missing {missing}, not live {unknown}")
        obs, reward, terminated, truncated, info = self._env.step(self._action_array(actions))
        crashed = ~self._env.state.uav_active[0]  # or failed as planned (info "failed"; ``[attrition]``)
        failed = info["failed"][0]
        ended, cut = bool(terminated[0]), bool(truncated[0])
        episode = {k: _plain(v[0]) for k, v in info["episode"].items()} if "episode" in info else None
        out: tuple[dict[str, Any], ...] = ({}, {}, {}, {}, {})
        for agent in self.agents:
            i = self.agent_name_mapping[agent]
            out[0][agent] = obs[0, i]
            out[1][agent] = float(reward[0, i])
            out[2][agent] = ended or bool(crashed[i])
            out[3][agent] = cut and not crashed[i]
            out[4][agent] = {"crashed": bool(crashed[i] and not failed[i]), "failed": bool(failed[i])} | (
                {"episode": episode} if episode else {})
        self.agents = [a for a in self.agents if not (out[2][a] or out[3][a])]
        return out  # type: ignore[return-value]

    def _action_array(self, actions: dict[str, Any]) -> np.ndarray:
        """(1, U) int or (1, U, 3) float actions; crashed UAVs (not live) hover, the env ignores them."""
        U = self._env.n_uav
        if self._env.action_set.is_discrete:
            array = np.zeros((1, U), np.int64)
            for agent, action in actions.items():
                value = np.asarray(action)
                if value.shape != () or value.dtype.kind not in "iu":
                    raise ValueError(f"action of {agent} must be one integer, got {action!r}")
                array[0, self.agent_name_mapping[agent]] = int(value)
            return array
        velocities = np.zeros((1, U, 3))
        for agent, action in actions.items():
            value = np.asarray(action, dtype=np.float64)
            if value.shape != (3,):
                raise ValueError(f"action of {agent} must be a velocity of shape (3,), got shape {value.shape}")
            velocities[0, self.agent_name_mapping[agent]] = value
        return velocities

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None


def _plain(value: np.generic) -> Any:
    """A metric as a Python scalar; NaN (never happened) becomes None."""
    item = value.item()
    return None if isinstance(item, float) and math.isnan(item) else item
