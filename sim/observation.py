"""The one observation builder, shared unchanged by training and the deployed agent.

A policy sees, per UAV (layout version :data:`OBS_LAYOUT_VERSION`, world frame):

=================  ====  ==========================================================
name               size  content (all roughly in [-1, 1])
=================  ====  ==========================================================
own_pos            3     position / size * 2 - 1
own_vel            3     last displacement / speed
obstacles          8*K   K nearest sensed/tracked obstacles by surface distance: relative
                         position / radar range (3), velocity / speed (3), surface distance /
                         radar range (1), present flag (1); zeros when absent
found_fraction     1     team's targets found / total
time_fraction      1     step / T (clipped to 2)
visit_patch        27    3x3x3 team visit counts around the own cell, log1p(n)/log1p(8) clipped
                         to 1; -1 for cells outside the space (walls)
unvisited_dir      6     fraction of never-visited cells beyond the own cell toward +x, -x,
                         +y, -y, +z, -z (0 when no cell lies that way)
peers              4*M   M nearest peers: relative position / size (3), present flag (1)
=================  ====  ==========================================================

Inputs are batched over B rows (E*U in training, 1 in an agent). The visit grid is given
per team (G grids) with ``grid_index`` (B,) mapping each row to its team's grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.scenario import Scenario

OBS_LAYOUT_VERSION = 1
K_OBSTACLES = 3
M_PEERS = 3
_PATCH = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1).reshape(-1, 3)
#: Visit-patch encoding indexed by count + 1: -1 for a wall (count -1), then log1p(n) / log1p(8)
#: for n = 0..8 visits (saturating at 8).
_VISIT_LUT = np.concatenate([[-1.0], np.log1p(np.arange(9.0)) / np.log1p(8.0)])


@dataclass(frozen=True)
class ObservationLayout:
    """Names and slices of the observation vector; ``dim`` is its length."""

    version: int
    names: tuple[str, ...]
    sizes: tuple[int, ...]

    @property
    def dim(self) -> int:
        return sum(self.sizes)

    def slice(self, name: str) -> slice:
        start = sum(self.sizes[: self.names.index(name)])
        return slice(start, start + self.sizes[self.names.index(name)])


def observation_layout(scenario: Scenario | None = None) -> ObservationLayout:
    """The layout (the same for every scenario in this version)."""
    del scenario
    return ObservationLayout(
        version=OBS_LAYOUT_VERSION,
        names=("own_pos", "own_vel", "obstacles", "found_fraction", "time_fraction", "visit_patch",
               "unvisited_dir", "peers"),
        sizes=(3, 3, 8 * K_OBSTACLES, 1, 1, 27, 6, 4 * M_PEERS),
    )


@dataclass(frozen=True)
class ObservationInputs:
    """What the builder needs, batched over B rows (world units, units/step).

    own_pos, own_vel (B,3); obstacle_pos, obstacle_vel (B,N,3), obstacle_radius (B,N),
    obstacle_valid (B,N) bool; peer_pos (B,P,3), peer_valid (B,P) bool; visits (G,gx,gy,gz);
    grid_index (B,) int; found_fraction (B,); step (B,) steps since the start.
    """

    own_pos: np.ndarray
    own_vel: np.ndarray
    obstacle_pos: np.ndarray
    obstacle_vel: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_valid: np.ndarray
    peer_pos: np.ndarray
    peer_valid: np.ndarray
    visits: np.ndarray
    grid_index: np.ndarray
    found_fraction: np.ndarray
    step: np.ndarray


def _obstacle_features(scenario: Scenario, inp: ObservationInputs) -> np.ndarray:
    B = inp.own_pos.shape[0]
    out = np.zeros((B, K_OBSTACLES, 8))
    if inp.obstacle_pos.shape[1] == 0:
        return out.reshape(B, -1)
    rel = inp.obstacle_pos - inp.own_pos[:, None, :]
    surface = np.linalg.norm(rel, axis=2) - inp.obstacle_radius
    key = np.where(inp.obstacle_valid, surface, np.inf)
    k = min(K_OBSTACLES, key.shape[1])
    order = np.argsort(key, axis=1, kind="stable")[:, :k]
    rows = np.arange(B)[:, None]
    present = np.isfinite(key[rows, order])
    radar = scenario.uav.radar_range
    out[:, :k, 0:3] = rel[rows, order] / radar
    out[:, :k, 3:6] = inp.obstacle_vel[rows, order] / scenario.uav.speed
    out[:, :k, 6] = np.clip(surface[rows, order] / radar, -1.0, 1.0)
    out[:, :k, 7] = 1.0
    out[:, :k] *= present[..., None]
    return out.reshape(B, -1)


def _slab_projection(grid_shape: tuple[int, int, int]) -> np.ndarray:
    """(gx*gy*gz, gx+gy+gz) 0/1 matrix summing a flattened grid into its x, y and z slabs."""
    gx, gy, gz = grid_shape
    ix, iy, iz = np.meshgrid(np.arange(gx), np.arange(gy), np.arange(gz), indexing="ij")
    proj = np.zeros((gx * gy * gz, gx + gy + gz), np.float32)
    rows = np.arange(gx * gy * gz)
    proj[rows, ix.ravel()] = 1.0
    proj[rows, gx + iy.ravel()] = 1.0
    proj[rows, gx + gy + iz.ravel()] = 1.0
    return proj


_PROJECTIONS: dict[tuple[int, int, int], np.ndarray] = {}


def _unvisited_per_slab(visits: np.ndarray) -> np.ndarray:
    """Never-visited cell counts per x, y and z slab: (G, gx + gy + gz), one matrix product."""
    shape = tuple(visits.shape[1:])
    proj = _PROJECTIONS.get(shape)  # type: ignore[arg-type]
    if proj is None:
        proj = _PROJECTIONS.setdefault(shape, _slab_projection(shape))  # type: ignore[arg-type]
    unvisited = (visits.reshape(visits.shape[0], -1) == 0).astype(np.float32)
    return (unvisited @ proj).astype(np.float64)


def _padded_visits(visits: np.ndarray) -> np.ndarray:
    """Visit grids (G, gx+2, gy+2, gz+2) with a one-cell wall of -1 around the space."""
    padded = np.full((visits.shape[0], *(n + 2 for n in visits.shape[1:])), -1, visits.dtype)
    padded[:, 1:-1, 1:-1, 1:-1] = visits
    return padded


def _visit_features(scenario: Scenario, inp: ObservationInputs) -> tuple[np.ndarray, np.ndarray]:
    grid = np.asarray(scenario.space.grid_shape)
    cell = np.minimum(np.maximum((inp.own_pos / scenario.space.cell_size).astype(np.int64), 0), grid - 1)
    padded = _padded_visits(inp.visits)
    pshape = np.asarray(padded.shape[1:])
    pstrides = np.array([pshape[1] * pshape[2], pshape[2], 1])
    own_flat = inp.grid_index * int(np.prod(pshape)) + (cell + 1) @ pstrides
    counts = padded.reshape(-1)[own_flat[:, None] + (_PATCH @ pstrides)[None, :]]
    patch = _VISIT_LUT[np.minimum(counts, len(_VISIT_LUT) - 2) + 1]
    per_slab = _unvisited_per_slab(inp.visits)  # (G, gx + gy + gz)
    direction = np.zeros((inp.own_pos.shape[0], 6))
    gi = inp.grid_index
    offset = 0
    for axis in range(3):
        n_axis = int(grid[axis])
        cum = np.cumsum(per_slab[:, offset:offset + n_axis], axis=1)
        offset += n_axis
        slab_cells = int(np.prod(grid)) // n_axis
        i = cell[:, axis]
        below = np.where(i > 0, cum[gi, np.maximum(i - 1, 0)], 0.0)
        above = cum[gi, -1] - cum[gi, i]
        n_above = (n_axis - 1 - i) * slab_cells
        n_below = i * slab_cells
        direction[:, 2 * axis] = np.where(n_above > 0, above / np.maximum(n_above, 1), 0.0)
        direction[:, 2 * axis + 1] = np.where(n_below > 0, below / np.maximum(n_below, 1), 0.0)
    return patch, direction


def _peer_features(scenario: Scenario, inp: ObservationInputs) -> np.ndarray:
    B = inp.own_pos.shape[0]
    out = np.zeros((B, M_PEERS, 4))
    if inp.peer_pos.shape[1] == 0:
        return out.reshape(B, -1)
    rel = inp.peer_pos - inp.own_pos[:, None, :]
    dist = np.where(inp.peer_valid, np.linalg.norm(rel, axis=2), np.inf)
    m = min(M_PEERS, dist.shape[1])
    order = np.argsort(dist, axis=1, kind="stable")[:, :m]
    rows = np.arange(B)[:, None]
    present = np.isfinite(dist[rows, order])
    out[:, :m, 0:3] = rel[rows, order] / np.asarray(scenario.space.size)
    out[:, :m, 3] = 1.0
    out[:, :m] *= present[..., None]
    return out.reshape(B, -1)


def build_observations(scenario: Scenario, inp: ObservationInputs) -> np.ndarray:
    """Observation vectors (B, layout.dim) float32 from :class:`ObservationInputs`."""
    size = np.asarray(scenario.space.size)
    patch, direction = _visit_features(scenario, inp)
    parts = [
        inp.own_pos / size * 2.0 - 1.0,
        inp.own_vel / scenario.uav.speed,
        _obstacle_features(scenario, inp),
        inp.found_fraction[:, None],
        np.minimum(inp.step / scenario.episode.time_limit_steps, 2.0)[:, None],
        patch,
        direction,
        _peer_features(scenario, inp),
    ]
    return np.concatenate(parts, axis=1).astype(np.float32)
