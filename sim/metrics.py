"""Episode metrics, accumulated per world while it runs.

Each finished episode reports (1-D arrays over the worlds that ended):

- ``success``: all targets found within T (``time_limit_steps``);
- ``steps_to_find_all``: the step at which the last target was found (NaN if never);
- ``targets_found``: how many were found; ``collisions``: UAV crashes (obstacle or UAV);
- ``border_crossings``: eq. 16 resets; ``reflexes``: eq. 14 reversals;
- ``coverage``: fraction of visit-grid cells some UAV entered;
- ``path_length``: world units flown, summed over the team;
- ``return``: undiscounted episode return, mean over UAVs; ``steps``: episode length.
"""

from __future__ import annotations

import numpy as np

from sim.scenario import Scenario
from sim.state import WorldState
from sim.world import StepEvents

METRIC_KEYS = ("env_index", "success", "steps_to_find_all", "targets_found", "collisions",
               "border_crossings", "reflexes", "coverage", "path_length", "return", "steps")


class EpisodeTracker:
    """Running sums for E worlds of U UAVs (kept per UAV, summed over the team on demand)."""

    def __init__(self, n_envs: int, n_uav: int, scenario: Scenario) -> None:
        self.time_limit = scenario.episode.time_limit_steps
        self.returns = np.zeros((n_envs, n_uav))
        self._collisions = np.zeros((n_envs, n_uav), np.int64)
        self._borders = np.zeros((n_envs, n_uav), np.int64)
        self._reflexes = np.zeros((n_envs, n_uav), np.int64)
        self._path = np.zeros((n_envs, n_uav))
        self.found_at = np.full(n_envs, np.nan)

    @property
    def collisions(self) -> np.ndarray:
        """(E,) UAV crashes so far this episode."""
        return self._collisions.sum(axis=1)

    @property
    def borders(self) -> np.ndarray:
        """(E,) eq. 16 border resets so far."""
        return self._borders.sum(axis=1)

    @property
    def reflexes(self) -> np.ndarray:
        """(E,) eq. 14 reversals so far."""
        return self._reflexes.sum(axis=1)

    @property
    def path(self) -> np.ndarray:
        """(E,) world units flown by the team so far."""
        return self._path.sum(axis=1)

    def running_sums(self) -> tuple[np.ndarray, ...]:
        """The per-world sums, for a compiled step to add to in place: returns (E,U) float64,
        collisions, borders, reflexes (E,U) int64, path (E,U) float64, found_at (E,) float64
        (NaN until the team has found every target)."""
        return self.returns, self._collisions, self._borders, self._reflexes, self._path, self.found_at

    def reset(self, env_index: np.ndarray) -> None:
        """Zero the sums of the listed worlds."""
        self.returns[env_index] = 0.0
        self._collisions[env_index] = 0
        self._borders[env_index] = 0
        self._reflexes[env_index] = 0
        self._path[env_index] = 0.0
        self.found_at[env_index] = np.nan

    def record(self, events: StepEvents, reward: np.ndarray, state: WorldState, active_before: np.ndarray) -> None:
        """Add one step (after ``step_world``; ``state.step`` already counts it)."""
        self.returns += reward
        self._collisions += events.collided
        self._borders += events.border
        self._reflexes += events.reflex
        flown = np.sqrt(np.einsum("euk,euk->eu", events.displacement, events.displacement))
        flown *= active_before
        self._path += flown
        done_now = events.all_found_now & np.isnan(self.found_at)
        if done_now.any():
            self.found_at[done_now] = state.step[done_now]

    def finish(self, env_index: np.ndarray, state: WorldState) -> dict[str, np.ndarray]:
        """Metrics of the episodes ending in ``env_index`` (call before resetting them)."""
        found_at = self.found_at[env_index]
        visited = (state.visits[env_index] > 0).reshape(len(env_index), -1)
        return {
            "env_index": np.asarray(env_index),
            "success": ~np.isnan(found_at) & (np.nan_to_num(found_at, nan=np.inf) <= self.time_limit),
            "steps_to_find_all": found_at.copy(),
            "targets_found": state.target_found[env_index].sum(axis=1),
            "collisions": self._collisions[env_index].sum(axis=1),
            "border_crossings": self._borders[env_index].sum(axis=1),
            "reflexes": self._reflexes[env_index].sum(axis=1),
            "coverage": visited.mean(axis=1),
            "path_length": self._path[env_index].sum(axis=1),
            "return": self.returns[env_index].mean(axis=1),
            "steps": state.step[env_index].astype(np.int64),
        }
