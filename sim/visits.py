"""Views of the team visit grid that the observation reads, computed whole or kept up to date.

The visit grid (G, gx, gy, gz) int counts ``n_p`` is the truth (:class:`sim.state.WorldState`).
Two views of it feed the observation (:mod:`sim.observation`):

- the *visit code* (G, gx+2, gy+2, gz+2) float32: each cell's count encoded as
  ``log1p(min(n, 8)) / log1p(8)`` with a one-cell wall of -1 around the space, so the 3x3x3
  patch around any cell is a plain gather;
- the *unvisited slabs* (G, gx+gy+gz) float32 (exact counts): the number of never-visited cells in each
  x slab, then each y slab, then each z slab;
- the *unvisited blocks* (G, 16) float32 (exact counts): the horizontal plane cut into 4 x 4
  blocks of columns (column (i, j) is in block (i*4 // gx, j*4 // gy), x-major), the number of
  columns of each block that no UAV has entered at any altitude.

:func:`visit_code` and :func:`unvisited_slabs` compute them from a grid (what a deployed agent
does once per decision); :class:`VisitViews` keeps them up to date in a batched env from the
cells entered each step, at a cost independent of the grid size.
"""

from __future__ import annotations

import functools

import numpy as np

#: Code of a visit count n (saturating at 8): log1p(n) / log1p(8).
VISIT_CODE_LUT = (np.log1p(np.arange(9.0)) / np.log1p(8.0)).astype(np.float32)
#: Code of a cell outside the space.
WALL_CODE = -1.0


def encode_counts(counts: np.ndarray) -> np.ndarray:
    """Visit code (float32, same shape) of non-negative visit counts."""
    return VISIT_CODE_LUT.take(counts, mode="clip")


def visit_code(visits: np.ndarray) -> np.ndarray:
    """Visit code (G, gx+2, gy+2, gz+2) float32 of visit grids (G, gx, gy, gz)."""
    code = np.full((visits.shape[0], *(n + 2 for n in visits.shape[1:])), WALL_CODE, np.float32)
    code[:, 1:-1, 1:-1, 1:-1] = encode_counts(visits)
    return code


def unvisited_slabs(visits: np.ndarray) -> np.ndarray:
    """Never-visited cells per x, y and z slab, (G, gx+gy+gz) float32, of grids (G, gx, gy, gz)."""
    unvisited = visits == 0
    return np.concatenate([np.count_nonzero(unvisited, axis=(2, 3)), np.count_nonzero(unvisited, axis=(1, 3)),
                           np.count_nonzero(unvisited, axis=(1, 2))], axis=1).astype(np.float32)


#: Blocks per horizontal axis of :func:`unvisited_blocks`.
BLOCKS_PER_AXIS = 4
N_BLOCKS = BLOCKS_PER_AXIS * BLOCKS_PER_AXIS


def column_blocks(grid_shape: tuple[int, int, int]) -> np.ndarray:
    """Block index (gx*gy,) int of every column (ix, iy), flattened x-major (ix*gy + iy);
    read-only (one array per grid shape, shared)."""
    return _column_blocks(tuple(int(n) for n in grid_shape))


@functools.lru_cache(maxsize=16)
def _column_blocks(grid_shape: tuple[int, ...]) -> np.ndarray:
    gx, gy, _ = grid_shape
    ix, iy = np.meshgrid(np.arange(gx), np.arange(gy), indexing="ij")
    blocks = ((ix * BLOCKS_PER_AXIS // gx) * BLOCKS_PER_AXIS + iy * BLOCKS_PER_AXIS // gy).ravel()
    blocks.setflags(write=False)
    return blocks


def block_sizes(grid_shape: tuple[int, int, int]) -> np.ndarray:
    """Columns per block (16,) float32 (0 for blocks a grid narrower than 4 leaves empty)."""
    return np.bincount(column_blocks(grid_shape), minlength=N_BLOCKS).astype(np.float32)


def unvisited_blocks(visits: np.ndarray) -> np.ndarray:
    """Never-visited columns per 4 x 4 horizontal block, (G, 16) float32, of grids (G, gx, gy, gz)."""
    G = visits.shape[0]
    grid = tuple(visits.shape[1:])
    unvisited = ~np.logical_or.reduce(visits.reshape(G, -1, grid[2]) > 0, axis=2)  # (G, gx*gy)
    blocks = column_blocks(grid)
    out = np.zeros((G, N_BLOCKS), np.float32)
    for g in range(G):
        out[g] = np.bincount(blocks, weights=unvisited[g], minlength=N_BLOCKS)
    return out


class VisitViews:
    """The visit code, unvisited slabs and unvisited blocks of E grids, kept up to date
    incrementally.

    ``code`` (E, gx+2, gy+2, gz+2) float32, ``slabs`` (E, gx+gy+gz) float32 and ``blocks``
    (E, 16) float32 always equal ``visit_code(visits)``, ``unvisited_slabs(visits)`` and
    ``unvisited_blocks(visits)`` of the grids they follow, provided
    every change to those grids is reported through :meth:`reset` or :meth:`entered`.
    """

    def __init__(self, n_envs: int, grid_shape: tuple[int, int, int]) -> None:
        gx, gy, gz = grid_shape
        ncell = gx * gy * gz
        self._empty_code = visit_code(np.zeros((1, gx, gy, gz), np.int32))[0]
        self._full_slabs = np.concatenate([np.full(gx, gy * gz), np.full(gy, gx * gz),
                                           np.full(gz, gx * gy)]).astype(np.float32)
        self._full_blocks = block_sizes(grid_shape)
        self.code = np.repeat(self._empty_code[None], n_envs, axis=0)
        self.slabs = np.repeat(self._full_slabs[None], n_envs, axis=0)
        self.blocks = np.repeat(self._full_blocks[None], n_envs, axis=0)
        # per env, column seen (some cell of it entered); flat cell -> flat column and its block
        self._gz = gz
        self._column_seen = np.zeros(n_envs * gx * gy, bool)
        self._column_block = column_blocks(grid_shape)
        self._env_column = np.arange(n_envs)[:, None] * (gx * gy)
        self._env_block = np.arange(n_envs)[:, None] * N_BLOCKS
        # flat cell -> flat index of that cell in the padded code grid, and its x, y, z slabs
        ix, iy, iz = np.meshgrid(np.arange(gx), np.arange(gy), np.arange(gz), indexing="ij")
        self._padded_cell = (((ix + 1) * (gy + 2) + iy + 1) * (gz + 2) + iz + 1).ravel()
        self._cell_slabs = np.stack([ix.ravel(), gx + iy.ravel(), gx + gy + iz.ravel()], axis=1)
        env = np.arange(n_envs)[:, None]
        self._env_cell = env * ncell
        self._env_code = env * self._empty_code.size
        self._env_slab = env[..., None] * (gx + gy + gz)
        self._claim = np.zeros(n_envs * ncell, np.intp)

    def reset(self, env_index: np.ndarray) -> None:
        """The grids of ``env_index`` were cleared (every count 0)."""
        self.code[env_index] = self._empty_code
        self.slabs[env_index] = self._full_slabs
        self.blocks[env_index] = self._full_blocks
        self._column_seen.reshape(len(self.blocks), -1)[env_index] = False

    def resync(self, visits: np.ndarray) -> None:
        """Recompute every view from the grids ``visits`` (E, gx, gy, gz) themselves (after
        an unpickle, or when another stepper kept only the public views up to date)."""
        self.code[...] = visit_code(visits)
        self.slabs[...] = unvisited_slabs(visits)
        self.blocks[...] = unvisited_blocks(visits)
        self._column_seen[...] = np.logical_or.reduce(visits.reshape(len(visits), -1, self._gz) > 0, axis=2).reshape(-1)

    def entered(self, visits: np.ndarray, cell: np.ndarray, first_visit: np.ndarray) -> None:
        """The UAVs' visits of this step are counted in ``visits`` (E, gx, gy, gz). cell (E,U)
        flat cell index within its grid (C order) of every UAV, flying or not; first_visit
        (E,U) bool: the UAV entered a cell whose count was 0 before this step."""
        flat = cell + self._env_cell
        # Re-encoding every UAV's cell is exact for the crashed ones too (their cells' counts
        # are read as they are) and cheaper than selecting the flying ones.
        self.code.reshape(-1).put(self._padded_cell.take(cell) + self._env_code,
                                  encode_counts(visits.reshape(-1).take(flat)))
        if not first_visit.any():
            return
        # Several UAVs may enter the same new cell in one step: exactly one of them claims it.
        ids = np.arange(flat.size).reshape(flat.shape)
        self._claim.put(flat[first_visit], ids[first_visit])
        claimed = first_visit & (self._claim.take(flat) == ids)
        slab = (self._cell_slabs.take(cell, axis=0) + self._env_slab).reshape(-1)
        removed = np.bincount(slab, weights=np.repeat(claimed.reshape(-1), 3), minlength=self.slabs.size)
        self.slabs -= removed.reshape(self.slabs.shape)
        self._columns_entered(cell, claimed, ids)

    def _columns_entered(self, cell: np.ndarray, claimed: np.ndarray, ids: np.ndarray) -> None:
        """Count the columns seen for the first time among the newly visited cells ``claimed``
        (E,U); several UAVs may enter new cells of one new column: one of them claims it."""
        column = cell // self._gz  # (E,U) flat column within its grid
        flat_col = column + self._env_column
        new_col = claimed & ~self._column_seen.take(flat_col)
        if not new_col.any():
            return
        self._claim.put(flat_col[new_col], ids[new_col])
        first = new_col & (self._claim.take(flat_col) == ids)
        self._column_seen.put(flat_col[first], True)
        block = (self._column_block.take(column) + self._env_block)[first]
        self.blocks -= np.bincount(block, minlength=self.blocks.size).reshape(self.blocks.shape)
