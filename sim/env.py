"""The paper's search environment, batched over ``n_envs`` worlds stepped in one numpy call.

Contract (the env's spec; the PettingZoo wrapper in :mod:`sim.pettingzoo_env` builds on it):

- ``reset()`` -> obs (E, U, D) float32, D = ``obs_dim`` (layout :mod:`sim.observation`).
- ``step(actions)`` -> ``(obs, reward, terminated, truncated, info)``:
  actions (E, U) int for discrete action sets or (E, U, 3) float world units/step for
  ``continuous``; reward (E, U) float32, eq. 19 per UAV; terminated (E,) the team found all
  targets (or every UAV crashed); truncated (E,) ``max_steps`` reached.
- With ``autoreset=True`` (default) ended worlds restart at once: their rows of ``obs`` are
  the first observation of the next episode and ``info["episode"]`` holds the metrics of
  the episodes that just ended (1-D arrays keyed as in :class:`EpisodeTracker`).
- ``info["active"]`` (E, U): UAVs flying at the start of the step (crashed UAVs are ignored).
- ``state``: the :class:`~sim.state.WorldState`, for baselines, plots and tests (read only).

Seeding: one ``numpy.random.Generator`` from ``seed`` drives layouts, motion and sensing, so
the same seed and actions give the same trajectory.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.actions import ActionSet, action_set_for
from sim.layout import reset_worlds
from sim.metrics import EpisodeTracker
from sim.observation import ObservationInputs, build_observations, observation_layout
from sim.reward import combine, reward_terms
from sim.scenario import Scenario
from sim.sensing import sense_obstacles
from sim.state import WorldState, allocate_state
from sim.world import StepEvents, step_world


class SearchEnv:
    """Batched multi-UAV target search (see the module docstring for the contract)."""

    def __init__(self, scenario: Scenario, n_envs: int = 1, seed: int = 0, *,
                 ablate_avoidance: bool = False, autoreset: bool = True) -> None:
        self.scenario = scenario
        self.n_envs = int(n_envs)
        self.n_uav = scenario.n_uav
        self.action_set: ActionSet = action_set_for(scenario.uav.action_set)
        self.layout = observation_layout(scenario)
        self.obs_dim = self.layout.dim
        self.ablate_avoidance = ablate_avoidance
        self.autoreset = autoreset
        self.rng = np.random.default_rng(seed)
        self.state: WorldState = allocate_state(scenario, self.n_envs)
        self.tracker = EpisodeTracker(self.n_envs, self.n_uav, scenario)
        self.last_events: StepEvents | None = None
        U = self.n_uav
        self._peer_index = np.array([[j for j in range(U) if j != i] for i in range(U)], dtype=np.int64)
        self._peer_index = self._peer_index.reshape(U, max(U - 1, 0))

    # ------------------------------------------------------------------ public API
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start every world afresh; returns obs (E, U, D)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        every = np.arange(self.n_envs)
        reset_worlds(self.scenario, self.state, every, self.rng)
        self.tracker.reset(every)
        self.last_events = None
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world one step (see the module docstring)."""
        actions = np.asarray(actions)
        expected = (self.n_envs, self.n_uav) if self.action_set.is_discrete else (self.n_envs, self.n_uav, 3)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        displacement = self.action_set.displacement(actions, self.scenario.uav.speed)
        active_before = self.state.uav_active.copy()
        events = step_world(self.scenario, self.state, displacement, self.rng,
                            reflex_enabled=not self.ablate_avoidance)
        self.last_events = events
        terms = reward_terms(self.scenario.reward, events, self.state.step, self.scenario.episode.time_limit_steps,
                             active_before, self.ablate_avoidance)
        reward = combine(self.scenario.reward, terms)
        self.tracker.record(events, reward, self.state, active_before)
        terminated = self.state.target_found.all(axis=1) | ~self.state.uav_active.any(axis=1)
        truncated = (self.state.step >= self.scenario.episode.max_steps) & ~terminated
        info: dict[str, Any] = {"active": active_before}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            info["episode"] = self.tracker.finish(done, self.state)
            if self.autoreset:
                reset_worlds(self.scenario, self.state, done, self.rng)
                self.tracker.reset(done)
        obs = self.observe()
        return obs, reward.astype(np.float32), terminated, truncated, info

    def observe(self) -> np.ndarray:
        """Observations of the current state, (E, U, D) float32 (radar is sampled here)."""
        E, U = self.n_envs, self.n_uav
        st = self.state
        det = sense_obstacles(self.scenario, st, self.rng)
        B = E * U
        peer_pos = st.uav_pos[:, self._peer_index].reshape(B, U - 1, 3)
        peer_valid = st.uav_active[:, self._peer_index].reshape(B, U - 1)
        found = np.repeat(st.target_found.mean(axis=1), U)
        inputs = ObservationInputs(
            own_pos=st.uav_pos.reshape(B, 3), own_vel=st.uav_vel.reshape(B, 3),
            obstacle_pos=det.position.reshape(B, -1, 3), obstacle_vel=det.velocity.reshape(B, -1, 3),
            obstacle_radius=det.radius.reshape(B, -1), obstacle_valid=det.valid.reshape(B, -1),
            peer_pos=peer_pos, peer_valid=peer_valid, visits=st.visits,
            grid_index=np.repeat(np.arange(E), U), found_fraction=found,
            step=np.repeat(st.step, U).astype(np.float64),
        )
        return build_observations(self.scenario, inputs).reshape(E, U, self.obs_dim)
