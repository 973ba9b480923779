"""The simulated radar: which obstacles each UAV sees this step, with seeded Gaussian noise and
a detection probability, so training sees what a deployed agent sees.

An obstacle is in range when its surface is within ``radar_range`` of the UAV. Measured
positions and velocities carry N(0, sigma^2) noise per axis (world units, units/step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.reflex import pair_sq_distances_t
from sim.scenario import Scenario
from sim.state import WorldState

#: Sample count from which :func:`standard_normal_f32` uses Box-Muller.
BOX_MULLER_MIN = 4096


@dataclass
class ObstacleDetections:
    """Per-UAV radar returns for all obstacles: position/velocity (E,U,O,3) in world units and
    units/step (noisy), radius (E,U,O), valid (E,U,O) bool (detected this step)."""

    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    valid: np.ndarray


def sense_obstacles(scenario: Scenario, state: WorldState, rng: np.random.Generator) -> ObstacleDetections:
    """Radar returns of every UAV for every obstacle, after the world step.

    The arrays are views of world-last storage ((3, O, U, E) for positions, see
    :mod:`sim.state`). Random draws, in this order, with shapes that never depend on the state
    (so the Generator is consumed the same way whatever the actions): (O,U,E) float32 uniforms
    when the detection probability is below 1, then the standard normals of
    :func:`standard_normal_f32`, (2, 3, O, U, E) when both noise sigmas are above 0, else
    (1, 3, O, U, E) for the one that is (the returns are float64)."""
    U = state.uav_pos.shape[1]
    sensing = scenario.sensing
    obstacles = state.obstacle_pos.T  # (3,O,E)
    surface = np.sqrt(pair_sq_distances_t(obstacles, state.uav_pos.T))  # (O,U,E)
    radius = np.repeat(state.obstacle_radius.T[:, None, :], U, axis=1)  # (O,U,E)
    surface -= radius
    valid = surface <= scenario.uav.radar_range
    valid &= state.uav_active.T[None]
    if sensing.obstacle_detection_prob < 1.0:
        valid &= rng.random(valid.shape, dtype=np.float32) < sensing.obstacle_detection_prob
    truths = (obstacles, state.obstacle_vel.T)
    sigmas = (sensing.position_noise_sigma, sensing.velocity_noise_sigma)
    noisy = [i for i in (0, 1) if sigmas[i] > 0]
    noise = standard_normal_f32(rng, (len(noisy), 3, *valid.shape)) if noisy else None
    seen = []
    for i in (0, 1):
        if i in noisy:
            assert noise is not None
            draw = noise[noisy.index(i)]
            draw *= sigmas[i]
            seen.append(draw + truths[i][:, :, None, :])
        else:
            seen.append(np.repeat(truths[i][:, :, None, :], U, axis=2))
    return ObstacleDetections(position=seen[0].T, velocity=seen[1].T, radius=radius.T, valid=valid.T)


def standard_normal_f32(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """N(0, 1) float32 samples of ``shape``. Small batches (n < :data:`BOX_MULLER_MIN`) come
    from ``rng.standard_normal`` (one call is cheapest there); larger ones from the Box-Muller
    transform of one (2, ceil(n/2)) float32 uniform draw, about twice as fast there (tails
    reach about 5.8 sigma with 24-bit uniforms)."""
    n = math.prod(shape)
    if n < BOX_MULLER_MIN:
        return rng.standard_normal(shape, dtype=np.float32)
    half = (n + 1) // 2
    u = rng.random((2, half), dtype=np.float32)
    radius = np.log1p(-u[0])  # u in [0, 1): 1 - u in (0, 1]
    radius *= -2.0
    np.sqrt(radius, out=radius)
    angle = u[1]
    angle *= np.float32(2.0 * np.pi)
    out = np.empty((2, half), np.float32)
    np.cos(angle, out=out[0])
    np.sin(angle, out=out[1])
    out *= radius
    return out.reshape(-1)[:n].reshape(shape)
