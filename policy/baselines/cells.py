"""The visit grid's cells as goals for baselines: their centres and which a known obstacle blocks.

World units (x east, y north, z up); flat cell index = C order over (gx, gy, gz), as
:func:`sim.world.cell_index` @ strides.
"""

from __future__ import annotations

import numpy as np

from policy.baselines.base import sensed_obstacles
from sim.env import SearchEnv
from sim.scenario import Scenario


def cell_centres(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (G,3), top_y (G,), strides (3,)): each visit cell's centre (the middle of its part
    inside the space), the y of its north edge, and the flat-index strides."""
    space = scenario.space
    gx, gy, gz = space.grid_shape
    ix, iy, iz = np.meshgrid(np.arange(gx), np.arange(gy), np.arange(gz), indexing="ij")
    cells = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)
    size = np.asarray(space.size, float)
    centres = np.minimum((cells + 0.5) * space.cell_size, (cells * space.cell_size + size) / 2.0)
    top_y = np.minimum((cells[:, 1] + 1) * space.cell_size, size[1])
    return centres, top_y, np.array([gy * gz, gz, 1])


def blocked_cells(env: SearchEnv, centres: np.ndarray, strides: np.ndarray, margin: float) -> np.ndarray:
    """(E,G) bool: cell centres (G,3) inside a known obstacle's keep-out (surface distance
    <= avoid_distance + margin), checked in a cube of cells around each known obstacle."""
    E = env.n_envs
    blocked = np.zeros((E, len(centres)), bool)
    obs = sensed_obstacles(env)
    e, o = np.nonzero(obs.known)
    if e.size == 0:
        return blocked
    space = env.scenario.space
    keep = obs.radius[e, o] + env.scenario.uav.avoid_distance + margin
    reach = int(np.ceil(keep.max() / space.cell_size)) + 1
    span = np.arange(-reach, reach + 1)
    offsets = np.stack(np.meshgrid(span, span, span, indexing="ij"), axis=-1).reshape(-1, 3)
    centre_cell = np.floor(obs.predicted_pos[e, o] / space.cell_size).astype(np.int64)
    cells = centre_cell[:, None, :] + offsets[None]
    inside = ((cells >= 0) & (cells < np.asarray(space.grid_shape))).all(axis=-1)
    flat = np.clip(cells, 0, np.asarray(space.grid_shape) - 1) @ strides
    gap = np.linalg.norm(centres[flat] - obs.predicted_pos[e, o][:, None, :], axis=-1)
    hit = inside & (gap <= keep[:, None])
    rows = np.broadcast_to(e[:, None], hit.shape)
    blocked[rows[hit], flat[hit]] = True
    return blocked
