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
    """Running sums for E worlds of U UAVs."""

    def __init__(self, n_envs: int, n_uav: int, scenario: Scenario) -> None:
        self.time_limit = scenario.episode.time_limit_steps
        self.returns = np.zeros((n_envs, n_uav))
        self.collisions = np.zeros(n_envs, np.int64)
        self.borders = np.zeros(n_envs, np.int64)
        self.reflexes = np.zeros(n_envs, np.int64)
        self.path = np.zeros(n_envs)
        self.found_at = np.full(n_envs, np.nan)

    def reset(self, env_index: np.ndarray) -> None:
        """Zero the sums of the listed worlds."""
        self.returns[env_index] = 0.0
        self.collisions[env_index] = 0
        self.borders[env_index] = 0
        self.reflexes[env_index] = 0
        self.path[env_index] = 0.0
        self.found_at[env_index] = np.nan

    def record(self, events: StepEvents, reward: np.ndarray, state: WorldState, active_before: np.ndarray) -> None:
        """Add one step (after ``step_world``; ``state.step`` already counts it)."""
        self.returns += reward
        self.collisions += events.collided.sum(axis=1)
        self.borders += events.border.sum(axis=1)
        self.reflexes += events.reflex.sum(axis=1)
        self.path += (np.linalg.norm(events.displacement, axis=2) * active_before).sum(axis=1)
        done_now = events.all_found_now & np.isnan(self.found_at)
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
            "collisions": self.collisions[env_index].copy(),
            "border_crossings": self.borders[env_index].copy(),
            "reflexes": self.reflexes[env_index].copy(),
            "coverage": visited.mean(axis=1),
            "path_length": self.path[env_index].copy(),
            "return": self.returns[env_index].mean(axis=1),
            "steps": state.step[env_index].astype(np.int64),
        }
