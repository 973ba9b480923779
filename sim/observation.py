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
coverage_blocks    16    the horizontal plane cut into 4 x 4 blocks (x-major, world frame): the
                         fraction of each block's columns no UAV of the team has entered at any
                         altitude (0 for an empty block)
peers              8*M   M nearest peers: relative position / size (3), the same / radar
                         range clipped to [-1, 1] (3, the close-range view), (distance -
                         separation) / radar range clipped to [-1, 1] (1), present flag (1)
=================  ====  ==========================================================

Version history: 1 had 4 features per peer (no close-range view: the 0.2-unit separation was
0.005 of a feature on a 40-unit map); 2 adds them (dim 77 -> 89); 3 adds ``coverage_blocks``, a
coarse map of where the team has not searched (``unvisited_dir`` counts 3D cells, most of which
a UAV at mid altitude never needs to enter), dim 105.

Inputs are batched over B rows (E*U in training, 1 in an agent). The visit grid is given
per team (G grids) with ``grid_index`` (B,) mapping each row to its team's grid. A batched env
may also pass the grid's views that :class:`sim.visits.VisitViews` keeps up to date
(``visit_code``, ``unvisited_slabs``); without them they are computed from ``visits``, with
the same result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.cache import per_scenario
from sim.scenario import Scenario
from sim.visits import N_BLOCKS, block_sizes, unvisited_blocks, unvisited_slabs, visit_code

OBS_LAYOUT_VERSION = 3
K_OBSTACLES = 3
M_PEERS = 3
_PATCH = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1).reshape(-1, 3)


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
               "unvisited_dir", "coverage_blocks", "peers"),
        sizes=(3, 3, 8 * K_OBSTACLES, 1, 1, 27, 6, N_BLOCKS, 8 * M_PEERS),
    )


@dataclass(frozen=True)
class ObservationInputs:
    """What the builder needs, batched over B rows (world units, units/step).

    own_pos, own_vel (B,3); obstacle_pos, obstacle_vel (B,N,3), obstacle_radius (B,N),
    obstacle_valid (B,N) bool; peer_pos (B,P,3), peer_valid (B,P) bool; visits (G,gx,gy,gz);
    grid_index (B,) int; found_fraction (B,); step (B,) steps since the start.
    Optional views of ``visits`` (computed from it when None): visit_code (G,gx+2,gy+2,gz+2),
    unvisited_slabs (G,gx+gy+gz) and unvisited_blocks (G,16), as :mod:`sim.visits` defines them;
    unvisited_fractions (G, 2(gx+gy+gz)) float32, ``unvisited_slabs @ dir_matrix`` (computed
    when None; :mod:`sim.comm` passes its own, each block of rows multiplied as the reference does).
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
    visit_code: np.ndarray | None = None
    unvisited_slabs: np.ndarray | None = None
    unvisited_blocks: np.ndarray | None = None
    unvisited_fractions: np.ndarray | None = None


@dataclass(frozen=True)
class _Constants:
    """Per-scenario numbers and tables of the builder (see :func:`_constants`)."""

    dim: int
    parts: dict[str, slice]
    pos_scale: np.ndarray  # (3, 1)
    inv_size: np.ndarray  # (3, 1, 1)
    inv_speed: float
    inv_radar: float
    separation: float
    inv_time_limit: float
    cell_size: float
    grid_max: np.ndarray  # (3, 1)
    cell_strides: tuple[int, int, int]
    code_size: int
    padded_cell: np.ndarray
    patch_offsets: np.ndarray
    dir_matrix: np.ndarray
    dir_cols: np.ndarray
    inv_block_size: np.ndarray  # (16,) float32, 0 for empty blocks


def _direction_tables(grid_shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The unvisited-direction rule as tables: ``dir_matrix`` (S, 2S) float32 maps unvisited
    slab counts (S = gx+gy+gz) to, per slab index i of each axis, the fraction of never-visited
    cells beyond i toward + (column 2s) and toward - (column 2s+1), 0 when no cell lies that
    way; ``dir_cols`` (gx*gy*gz, 6) picks a cell's +x, -x, +y, -y, +z, -z columns."""
    n_slabs = sum(grid_shape)
    ncell = int(np.prod(grid_shape))
    matrix = np.zeros((n_slabs, 2 * n_slabs), np.float32)
    offset = 0
    for n_axis in grid_shape:
        slab_cells = ncell // n_axis
        for i in range(n_axis):
            n_above, n_below = (n_axis - 1 - i) * slab_cells, i * slab_cells
            if n_above:
                matrix[offset + i + 1:offset + n_axis, 2 * (offset + i)] = 1.0 / n_above
            if n_below:
                matrix[offset:offset + i, 2 * (offset + i) + 1] = 1.0 / n_below
        offset += n_axis
    gx, gy, _ = grid_shape
    ix, iy, iz = np.meshgrid(*(np.arange(n) for n in grid_shape), indexing="ij")
    slab = np.stack([ix.ravel(), gx + iy.ravel(), gx + gy + iz.ravel()], axis=1)
    cols = np.repeat(2 * slab, 2, axis=1) + np.array([0, 1, 0, 1, 0, 1])
    return matrix, cols


@per_scenario
def _constants(scenario: Scenario) -> _Constants:
    layout = observation_layout(scenario)
    size = np.asarray(scenario.space.size, float)
    gx, gy, gz = scenario.space.grid_shape
    grid = (gx, gy, gz)
    padded = np.array([gy + 2, gz + 2])
    ix, iy, iz = np.meshgrid(np.arange(gx), np.arange(gy), np.arange(gz), indexing="ij")
    dir_matrix, dir_cols = _direction_tables(grid)
    return _Constants(
        dim=layout.dim, parts={name: layout.slice(name) for name in layout.names},
        pos_scale=(2.0 / size)[:, None], inv_size=(1.0 / size)[:, None, None], inv_speed=1.0 / scenario.uav.speed,
        inv_radar=1.0 / scenario.uav.radar_range, separation=scenario.uav.separation,
        inv_time_limit=1.0 / scenario.episode.time_limit_steps,
        cell_size=scenario.space.cell_size, grid_max=(np.asarray(grid, np.intp) - 1)[:, None],
        cell_strides=(gy * gz, gz, 1), code_size=(gx + 2) * int(padded.prod()),
        padded_cell=(((ix + 1) * padded[0] + iy + 1) * padded[1] + iz + 1).ravel(),
        patch_offsets=_PATCH @ np.array([padded[0] * padded[1], padded[1], 1], np.intp),
        dir_matrix=dir_matrix, dir_cols=dir_cols,
        inv_block_size=np.divide(1.0, sizes := block_sizes(grid), out=np.zeros_like(sizes), where=sizes > 0),
    )


# The features are computed on reverse-axes views (rows last: (3, N, B) for obstacle_pos),
# contiguous when the env passes world-last inputs, so the loops run over the rows innermost.

def _distances(rel: np.ndarray) -> np.ndarray:
    """Norms (N, B) of rows-last vectors rel (3, N, B), summed x, y, z in that order."""
    sq = rel * rel
    dist = sq[0] + sq[1]
    dist += sq[2]
    return np.sqrt(dist, out=dist)


def _nearest_first(features: np.ndarray, key: np.ndarray, valid: np.ndarray, k: int, out: np.ndarray) -> None:
    """Write the ``k`` rows of ``features`` (B,N,F) with the smallest ``key`` (N,B) among the
    valid (N,B) ones (stable order) into ``out`` (B, k*F); rows past N are 0. Features of
    invalid rows must already be 0."""
    B, N, F = features.shape
    order = np.argsort(np.where(valid, key, np.inf).T, axis=1, kind="stable")
    m = min(k, N)
    if m < N:
        order = order[:, :m]
    order += np.arange(0, B * N, N)[:, None]
    out[:, :m * F] = features.reshape(B * N, F).take(order.reshape(-1), axis=0).reshape(B, m * F)
    if m < k:
        out[:, m * F:] = 0.0


def _obstacle_features(c: _Constants, inp: ObservationInputs, own: np.ndarray, out: np.ndarray) -> None:
    """K nearest valid obstacles by surface distance: rel pos / radar, vel / speed,
    clip(surface / radar, -1, 1), present flag, zeros when absent; written into ``out``
    (B, 8K). own (3, B)."""
    B, N = inp.obstacle_valid.shape
    if N == 0:
        out[:] = 0.0
        return
    valid = inp.obstacle_valid.T
    rel = inp.obstacle_pos.transpose(2, 1, 0) - own[:, None, :]
    surface = _distances(rel)
    surface -= inp.obstacle_radius.T
    feat = np.empty((B, N, 8), np.float32)
    feat_t = feat.transpose(2, 1, 0)
    per_radar = valid * c.inv_radar  # the scale, 0 for an absent obstacle
    np.multiply(rel, per_radar, out=feat_t[0:3])
    np.multiply(inp.obstacle_vel.transpose(2, 1, 0), valid * c.inv_speed, out=feat_t[3:6])
    scaled = feat_t[6]
    np.multiply(surface, per_radar, out=scaled)
    np.minimum(scaled, 1.0, out=scaled)
    np.maximum(scaled, -1.0, out=scaled)
    feat_t[7] = valid
    _nearest_first(feat, surface, valid, K_OBSTACLES, out)


def _peer_features(c: _Constants, inp: ObservationInputs, own: np.ndarray, out: np.ndarray) -> None:
    """M nearest valid peers: rel pos / size, clip(rel pos / radar, -1, 1),
    clip((distance - separation) / radar, -1, 1), present flag, zeros when absent; written
    into ``out`` (B, 8M). own (3, B)."""
    B, P = inp.peer_valid.shape
    if P == 0:
        out[:] = 0.0
        return
    valid = inp.peer_valid.T
    rel = inp.peer_pos.transpose(2, 1, 0) - own[:, None, :]
    distance = _distances(rel)
    feat = np.empty((B, P, 8), np.float32)
    feat_t = feat.transpose(2, 1, 0)
    np.multiply(rel, valid * c.inv_size, out=feat_t[0:3])
    per_radar = valid * c.inv_radar
    close = feat_t[3:7]
    np.multiply(rel, per_radar, out=close[0:3])
    np.multiply(distance - c.separation, per_radar, out=close[3])
    np.minimum(close, 1.0, out=close)
    np.maximum(close, -1.0, out=close)
    feat_t[7] = valid
    _nearest_first(feat, distance, valid, M_PEERS, out)


def _visit_features(c: _Constants, inp: ObservationInputs, own: np.ndarray, patch_out: np.ndarray,
                    dir_out: np.ndarray) -> None:
    """The 3x3x3 visit-code patch around each row's cell and the unvisited fraction toward
    each of the six directions (see :mod:`sim.visits` and :func:`_direction_tables`)."""
    cell = (own / c.cell_size).astype(np.intp)
    np.maximum(cell, 0, out=cell)
    np.minimum(cell, c.grid_max, out=cell)
    sx, sy, _ = c.cell_strides
    cell_flat = cell[0] * sx
    cell_flat += cell[1] * sy
    cell_flat += cell[2]
    code = inp.visit_code if inp.visit_code is not None else visit_code(inp.visits)
    slabs = inp.unvisited_slabs if inp.unvisited_slabs is not None else unvisited_slabs(inp.visits)
    centre = c.padded_cell.take(cell_flat)
    centre += inp.grid_index * c.code_size
    patch_out[...] = code.reshape(-1).take(centre[:, None] + c.patch_offsets)
    fractions = inp.unvisited_fractions if inp.unvisited_fractions is not None else slabs @ c.dir_matrix
    cols = c.dir_cols.take(cell_flat, axis=0)
    cols += (inp.grid_index * fractions.shape[1])[:, None]
    fractions.reshape(-1).take(cols, out=dir_out)


def build_observations(scenario: Scenario, inp: ObservationInputs) -> np.ndarray:
    """Observation vectors (B, layout.dim) float32, C-contiguous, from :class:`ObservationInputs`."""
    c = _constants(scenario)
    out = np.empty((inp.own_pos.shape[0], c.dim), np.float32)
    out_t = out.T
    parts = c.parts
    own = inp.own_pos.T
    np.subtract(own * c.pos_scale, 1.0, out=out_t[parts["own_pos"]])
    np.multiply(inp.own_vel.T, c.inv_speed, out=out_t[parts["own_vel"]])
    _obstacle_features(c, inp, own, out[:, parts["obstacles"]])
    out_t[parts["found_fraction"].start] = inp.found_fraction
    np.minimum(inp.step * c.inv_time_limit, 2.0, out=out_t[parts["time_fraction"].start])
    _visit_features(c, inp, own, out[:, parts["visit_patch"]], out[:, parts["unvisited_dir"]])
    blocks = inp.unvisited_blocks if inp.unvisited_blocks is not None else unvisited_blocks(inp.visits)
    np.multiply(blocks.take(inp.grid_index, axis=0), c.inv_block_size, out=out[:, parts["coverage_blocks"]])
    _peer_features(c, inp, own, out[:, parts["peers"]])
    return out
