"""The simulated radar: which obstacles each UAV sees this step, with seeded Gaussian noise and
a detection probability, so training sees what a deployed agent sees.

An obstacle is in range when its surface is within ``radar_range`` of the UAV. Measured
positions and velocities carry N(0, sigma^2) noise per axis (world units, units/step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.scenario import Scenario
from sim.state import WorldState
from sim.world import obstacle_surface_distance


@dataclass
class ObstacleDetections:
    """Per-UAV radar returns for all obstacles: position/velocity (E,U,O,3) in world units and
    units/step (noisy), radius (E,U,O), valid (E,U,O) bool (detected this step)."""

    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    valid: np.ndarray


def sense_obstacles(scenario: Scenario, state: WorldState, rng: np.random.Generator) -> ObstacleDetections:
    """Radar returns of every UAV for every obstacle, after the world step."""
    E, U = state.uav_pos.shape[:2]
    O = state.obstacle_pos.shape[1]
    sensing = scenario.sensing
    surface = obstacle_surface_distance(state.uav_pos, state.obstacle_pos, state.obstacle_radius)
    valid = (surface <= scenario.uav.radar_range) & state.uav_active[..., None]
    if sensing.obstacle_detection_prob < 1.0:
        valid &= rng.random((E, U, O)) < sensing.obstacle_detection_prob
    position = np.broadcast_to(state.obstacle_pos[:, None], (E, U, O, 3))
    velocity = np.broadcast_to(state.obstacle_vel[:, None], (E, U, O, 3))
    if sensing.position_noise_sigma > 0:
        position = position + rng.standard_normal((E, U, O, 3)) * sensing.position_noise_sigma
    if sensing.velocity_noise_sigma > 0:
        velocity = velocity + rng.standard_normal((E, U, O, 3)) * sensing.velocity_noise_sigma
    radius = np.broadcast_to(state.obstacle_radius[:, None], (E, U, O))
    return ObstacleDetections(position=position, velocity=velocity, radius=radius, valid=valid)
