"""The batched world state: plain numpy arrays with a leading ``(n_envs, ...)`` shape.

All positions are world units (x east, y north, z up, origin at a corner of the space);
velocities are world units per step. Shapes use E = n_envs, U = n_uav, O = n_obstacles,
T = n_targets and (gx, gy, gz) = the visit grid.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sim.scenario import Scenario

#: Motion codes stored in ``obstacle_motion`` / ``target_motion``.
MOTION_CODES = {"static": 0, "bounce": 1, "patrol": 2, "random_walk": 3}


@dataclass
class WorldState:
    """Everything that changes during an episode, for E worlds at once.

    uav_pos (E,U,3), uav_vel (E,U,3): position and last displacement per step.
    uav_active (E,U) bool: False once a UAV has crashed (it stays put, senses nothing).
    obstacle_pos/vel (E,O,3), obstacle_radius (E,O), obstacle_motion (E,O) int8 (MOTION_CODES),
    obstacle_speed (E,O), obstacle_turn_sigma (E,O) rad/step, obstacle_waypoints (E,O,2,3)
    and obstacle_to_second (E,O) bool (a patrol heading for waypoint 1).
    target_pos/vel (E,T,3), target_found (E,T) bool, target_motion (E,T), target_speed (E,T),
    target_turn_sigma (E,T).
    visits (E,gx,gy,gz) int32: team visit counts n_p (eq. 11).
    step (E,) int32: steps taken in the current episode.
    """

    uav_pos: np.ndarray
    uav_vel: np.ndarray
    uav_active: np.ndarray
    obstacle_pos: np.ndarray
    obstacle_vel: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_motion: np.ndarray
    obstacle_speed: np.ndarray
    obstacle_turn_sigma: np.ndarray
    obstacle_waypoints: np.ndarray
    obstacle_to_second: np.ndarray
    target_pos: np.ndarray
    target_vel: np.ndarray
    target_found: np.ndarray
    target_motion: np.ndarray
    target_speed: np.ndarray
    target_turn_sigma: np.ndarray
    visits: np.ndarray
    step: np.ndarray

    @property
    def n_envs(self) -> int:
        return self.uav_pos.shape[0]

    def copy(self) -> WorldState:
        """A deep copy (arrays copied)."""
        return WorldState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def select(self, env_index: np.ndarray | int) -> WorldState:
        """The worlds at ``env_index`` as a new state (copies), keeping the leading axis."""
        index = np.atleast_1d(env_index)
        return WorldState(**{f.name: getattr(self, f.name)[index].copy() for f in fields(self)})


def allocate_state(scenario: Scenario, n_envs: int) -> WorldState:
    """Zeroed state arrays of the right shapes for ``n_envs`` worlds of ``scenario``."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    E, U, O, T = n_envs, scenario.n_uav, scenario.n_obstacles, scenario.n_targets
    gx, gy, gz = scenario.space.grid_shape
    return WorldState(
        uav_pos=np.zeros((E, U, 3)), uav_vel=np.zeros((E, U, 3)), uav_active=np.ones((E, U), bool),
        obstacle_pos=np.zeros((E, O, 3)), obstacle_vel=np.zeros((E, O, 3)),
        obstacle_radius=np.ones((E, O)), obstacle_motion=np.zeros((E, O), np.int8),
        obstacle_speed=np.zeros((E, O)), obstacle_turn_sigma=np.zeros((E, O)),
        obstacle_waypoints=np.zeros((E, O, 2, 3)), obstacle_to_second=np.ones((E, O), bool),
        target_pos=np.zeros((E, T, 3)), target_vel=np.zeros((E, T, 3)),
        target_found=np.zeros((E, T), bool), target_motion=np.zeros((E, T), np.int8),
        target_speed=np.zeros((E, T)), target_turn_sigma=np.zeros((E, T)),
        visits=np.zeros((E, gx, gy, gz), np.int32), step=np.zeros(E, np.int32),
    )
