"""The batched world state: plain numpy arrays with a leading ``(n_envs, ...)`` shape.

All positions are world units (x east, y north, z up, origin at a corner of the space);
velocities are world units per step. Shapes use E = n_envs, U = n_uav, O = n_obstacles,
T = n_targets and (gx, gy, gz) = the visit grid.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sim.scenario import Scenario


@dataclass
class WorldState:
    """Everything that changes during an episode, for E worlds at once.

    uav_pos (E,U,3), uav_vel (E,U,3): position and last displacement per step.
    uav_active (E,U) bool: False once a UAV has crashed or failed (it stays put, senses nothing).
    uav_failed (E,U) bool: the UAV failed as planned (:mod:`sim.attrition`; it is then inactive,
    not crashed); uav_failure_step (E,U) int32: the plan, the step at which it fails (-1: never).
    obstacle_pos/vel (E,O,3), obstacle_radius (E,O), obstacle_motion (E,O) int8 (:data:`sim.motion_codes.MOTION_CODES`),
    obstacle_speed (E,O), obstacle_turn_sigma (E,O) rad/step, obstacle_waypoints (E,O,2,3)
    and obstacle_to_second (E,O) bool (a patrol heading for waypoint 1).
    target_pos/vel (E,T,3), target_found (E,T) bool, target_motion (E,T), target_speed (E,T),
    target_turn_sigma (E,T); for evasive targets (:mod:`sim.evasion`, 0 for others)
    target_sense_range (E,T) world units and target_flee_speed (E,T) units/step.
    visits (E,gx,gy,gz) int32: team visit counts n_p (eq. 11), C-contiguous.
    step (E,) int32: steps taken in the current episode.

    Memory layout: :func:`allocate_state` stores every other array world-last (its reverse-axes
    view ``a.T`` is C-contiguous), so the batched kernels loop over the worlds innermost.
    Index them as usual; any layout gives the same results, only slower.
    """

    uav_pos: np.ndarray
    uav_vel: np.ndarray
    uav_active: np.ndarray
    uav_failed: np.ndarray
    uav_failure_step: np.ndarray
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
    target_sense_range: np.ndarray
    target_flee_speed: np.ndarray
    visits: np.ndarray
    step: np.ndarray

    @property
    def n_envs(self) -> int:
        return self.uav_pos.shape[0]

    def copy(self) -> WorldState:
        """A deep copy (arrays copied, memory layout kept)."""
        return WorldState(**{f.name: getattr(self, f.name).copy(order="K") for f in fields(self)})

    def select(self, env_index: np.ndarray | int) -> WorldState:
        """The worlds at ``env_index`` as a new state (copies), keeping the leading axis."""
        index = np.atleast_1d(env_index)
        return WorldState(**{f.name: _same_layout(getattr(self, f.name)[index], f.name) for f in fields(self)})


def _world_last(shape: tuple[int, ...], fill: float | bool, dtype: type = np.float64) -> np.ndarray:
    """An array of ``shape`` whose reverse-axes view is C-contiguous."""
    return np.full(shape[::-1], fill, dtype).T


def _same_layout(array: np.ndarray, name: str) -> np.ndarray:
    """A copy of ``array`` in the layout :func:`allocate_state` gives the field ``name``."""
    if name == "visits":
        return np.ascontiguousarray(array)
    return np.ascontiguousarray(array.T).T


def allocate_state(scenario: Scenario, n_envs: int) -> WorldState:
    """Zeroed state arrays of the right shapes for ``n_envs`` worlds of ``scenario``."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    E, U, O, T = n_envs, scenario.n_uav, scenario.n_obstacles, scenario.n_targets
    gx, gy, gz = scenario.space.grid_shape
    z = _world_last
    return WorldState(
        uav_pos=z((E, U, 3), 0.0), uav_vel=z((E, U, 3), 0.0), uav_active=z((E, U), True, bool),
        uav_failed=z((E, U), False, bool), uav_failure_step=z((E, U), -1, np.int32),
        obstacle_pos=z((E, O, 3), 0.0), obstacle_vel=z((E, O, 3), 0.0),
        obstacle_radius=z((E, O), 1.0), obstacle_motion=z((E, O), 0, np.int8),
        obstacle_speed=z((E, O), 0.0), obstacle_turn_sigma=z((E, O), 0.0),
        obstacle_waypoints=z((E, O, 2, 3), 0.0), obstacle_to_second=z((E, O), True, bool),
        target_pos=z((E, T, 3), 0.0), target_vel=z((E, T, 3), 0.0),
        target_found=z((E, T), False, bool), target_motion=z((E, T), 0, np.int8),
        target_speed=z((E, T), 0.0), target_turn_sigma=z((E, T), 0.0),
        target_sense_range=z((E, T), 0.0), target_flee_speed=z((E, T), 0.0),
        visits=np.zeros((E, gx, gy, gz), np.int32), step=np.zeros(E, np.int32),
    )
