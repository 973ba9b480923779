"""The target-probability map of ``bayes-search``: where an unfound target may be, batched over worlds.

The map ``p`` (E, nx, ny, nz) is the probability that one unfound target lies in each cell of a
grid finer than the visit grid (``per_coarse`` cells per visit cell and axis, so that a cell is
small beside the radar range: a coarse cell seen in part would otherwise count as seen whole).
It sums to 1 in every world. Targets are independent and identically distributed, so the same
map holds for every target still unfound: a found target removes its own mass and the remaining
targets keep the posterior (their prior stays uniform over unsearched space).

Bayes' rule with negative information (Koopman's detection theory; Stone, *Theory of Optimal
Search*, 1975, ch. 2): a cell swept by a radar that detects a target in it with probability
``P_d * f`` (``f`` the fraction of the cell within radar range) and saw nothing becomes
``p <- p (1 - P_d f) / normaliser``; several UAVs multiply their miss factors. Motion
(Bourgault, Furukawa and Durrant-Whyte 2003, "Coordinated decentralized search for a lost
target in a Bayesian world": the prediction step of the recursive Bayes filter): before each
update the map diffuses by the targets' motion model, here a reflecting neighbour diffusion
whose per-axis variance per step is that of the scenario's random walk
(:func:`random_walk_variance`); static targets do not diffuse.

World units throughout (x east, y north, z up); cell (i, j, k) spans ``[i, i+1) * cell`` etc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sim.scenario import Scenario

#: Fine cells per radar range: the map's cell is at most radar_range / this.
CELLS_PER_RADAR_RANGE = 3
#: Sub-cell positions per axis at which a sensor's footprint is tabulated.
SENSOR_QUANTA = 6
#: Sample points per axis and cell that measure the fraction of a cell within range.
CELL_SAMPLES = 4
#: Largest diffusion rate (per axis and step, in cells) of one explicit sub-step (stable below 1/2).
MAX_RATE_PER_SUBSTEP = 0.45


@dataclass(frozen=True)
class BeliefGrid:
    """The map's grid: ``cell`` world units, ``shape`` (nx, ny, nz) = the visit grid times
    ``per_coarse`` per axis (it may overhang the space by less than one visit cell)."""

    cell: float
    shape: tuple[int, int, int]
    per_coarse: int

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    def centres(self) -> np.ndarray:
        """Cell centres (nx, ny, nz, 3), world units."""
        axes = [(np.arange(n) + 0.5) * self.cell for n in self.shape]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def belief_grid(scenario: Scenario) -> BeliefGrid:
    """The grid for ``scenario``: the visit grid refined until a cell is <= radar_range / 3."""
    coarse = scenario.space.cell_size
    k = max(1, math.ceil(CELLS_PER_RADAR_RANGE * coarse / scenario.uav.radar_range - 1e-9))
    gx, gy, gz = scenario.space.grid_shape
    return BeliefGrid(cell=coarse / k, shape=(gx * k, gy * k, gz * k), per_coarse=k)


def _cell_samples(cell: float, samples: int) -> np.ndarray:
    """(S^3, 3) offsets of evenly spread sample points inside one cell, world units."""
    s = (np.arange(samples) + 0.5) / samples * cell
    return np.stack(np.meshgrid(s, s, s, indexing="ij"), axis=-1).reshape(-1, 3)


def region_fraction(grid: BeliefGrid, lo: np.ndarray, hi: np.ndarray, exclude_centres: np.ndarray | None = None,
                    exclude_radius: float = 0.0, samples: int = CELL_SAMPLES) -> np.ndarray:
    """(nx, ny, nz): fraction of each cell inside the box [lo, hi] (3,) and farther than
    ``exclude_radius`` from every point of ``exclude_centres`` (K, 3), by sampling.

    One x-slab of cells at a time: the sample points of the whole grid at once were
    ``nx ny nz S^3 3`` floats (134 MB on ``swarm32``'s 80 x 80 x 6 grid), the peak of a deployed
    agent's memory while its bayes-search set up; a slab is ``1/nx`` of that."""
    offsets = _cell_samples(grid.cell, samples)  # (S,3)
    centres = exclude_centres is not None and len(exclude_centres) and exclude_radius > 0
    corners = np.floor(grid.centres() / grid.cell) * grid.cell  # (nx,ny,nz,3): each cell's low corner
    out = np.empty(grid.shape)
    for i in range(grid.shape[0]):
        points = corners[i][..., None, :] + offsets  # (ny,nz,S,3)
        inside = ((points >= lo) & (points <= hi)).all(axis=-1)
        if centres:
            for centre in np.asarray(exclude_centres, float):
                inside &= np.sum((points - centre) ** 2, axis=-1) >= exclude_radius ** 2
        out[i] = inside.mean(axis=-1)
    return out


def ball_complement(grid: BeliefGrid, centre: np.ndarray, radius: float, samples: int = 2
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(flat cells (K,), fraction (K,)): the share of each cell near a ball (centre (3,), radius,
    world units) that lies outside it, for the cells of the ball's bounding box inside the grid."""
    shape = np.asarray(grid.shape)
    lo = np.clip(np.floor((centre - radius) / grid.cell).astype(np.int64), 0, shape - 1)
    hi = np.clip(np.floor((centre + radius) / grid.cell).astype(np.int64), 0, shape - 1)
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
    cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    points = cells[:, None, :] * grid.cell + _cell_samples(grid.cell, samples)[None]
    outside = (np.sum((points - centre) ** 2, axis=-1) >= radius ** 2).mean(axis=1)
    flat = cells @ np.array([shape[1] * shape[2], shape[2], 1])
    return flat, outside


def random_walk_variance(speed: float, turn_sigma_rad: float, horizon_steps: float) -> float:
    """Per-axis position variance per step (world units^2) of the random walk of
    :mod:`sim.motion`: speed ``v`` per step, heading turned by N(0, sigma^2) per axis each
    step, so the heading decorrelates over tau = 1 / sigma^2 steps and, in 3D, the long-run
    variance grows by v^2 (2 tau - 1) / 3 per step and axis. tau is capped at ``horizon_steps``
    / 4 (a nearly straight walk is not a diffusion within an episode)."""
    if speed <= 0:
        return 0.0
    tau = min(1.0 / max(turn_sigma_rad, 1e-9) ** 2, max(horizon_steps / 4.0, 1.0))
    return speed ** 2 * max(2.0 * tau - 1.0, 1.0) / 3.0


def target_motion_model(scenario: Scenario) -> tuple[str, float]:
    """(motion name, per-axis variance per step in world units^2) of the scenario's targets.

    Static targets: 0. Every moving model is read as the random walk of
    :func:`random_walk_variance` at its speed (for ``bounce`` and for evasive targets that is
    a model mismatch: they are not a random walk); a fixed layout takes its fastest target."""
    horizon = scenario.episode.time_limit_steps
    if scenario.layout == "random" and scenario.random_layout is not None:
        rl = scenario.random_layout
        motion = rl.target_motion
        if motion == "static":
            return motion, 0.0
        return motion, random_walk_variance(float(rl.target_speed), float(rl.target_turn_sigma_rad), horizon)
    moving = [t for t in scenario.targets if t.motion != "static"]
    if not moving:
        return "static", 0.0
    fastest = max(moving, key=lambda t: t.speed if t.motion != "bounce" else float(np.linalg.norm(t.velocity)))
    speed = fastest.speed if fastest.motion != "bounce" else float(np.linalg.norm(fastest.velocity))
    return fastest.motion, random_walk_variance(speed, fastest.turn_sigma_rad, horizon)


def apply_misses(p: np.ndarray, miss: np.ndarray) -> np.ndarray:
    """Bayes' rule for sweeps that saw nothing: ``p * miss`` renormalised per world, in place.
    p, miss (E, ...) with miss = prod over sensors of (1 - P_d f) in [0, 1]. A world whose
    mass would vanish keeps its map (nothing left to learn there)."""
    p *= miss
    total = p.reshape(p.shape[0], -1).sum(axis=1)
    ok = total > 1e-300
    p[ok] /= total[ok].reshape((-1,) + (1,) * (p.ndim - 1))
    return p


def diffuse(p: np.ndarray, rate: float) -> np.ndarray:
    """One step of reflecting neighbour diffusion on p (E, nx, ny, nz), in place: along each axis
    every cell sends ``rate`` of its mass to each neighbour (none across the walls), so the
    per-axis variance grows by 2 * rate cells^2 per step and the mass is kept. Rates above
    :data:`MAX_RATE_PER_SUBSTEP` are split into equal explicit sub-steps."""
    if rate <= 0:
        return p
    substeps = max(1, math.ceil(rate / MAX_RATE_PER_SUBSTEP))
    r = rate / substeps
    for _ in range(substeps):
        for axis in (1, 2, 3):
            if p.shape[axis] < 2:
                continue
            flow = np.diff(p, axis=axis)
            flow *= r  # mass from cell i+1 to cell i (negative: the other way)
            lower = [slice(None)] * p.ndim
            upper = [slice(None)] * p.ndim
            lower[axis], upper[axis] = slice(None, -1), slice(1, None)
            p[tuple(lower)] += flow
            p[tuple(upper)] -= flow
    return p


@dataclass(frozen=True)
class Footprint:
    """Detection fractions of a sensor near cell (0,0,0): ``offsets`` (W,3) int cell offsets,
    ``fraction`` (Q,Q,Q,W) the share of cell ``offset`` within range of a sensor at sub-cell
    position ((q + 0.5) / Q) * cell; the range is shrunk by the quantisation error so a sweep
    never counts ground it may not have seen."""

    offsets: np.ndarray
    fraction: np.ndarray
    quanta: int


@lru_cache(maxsize=16)
def radar_footprint(radar_range: float, cell: float, nz: int, quanta: int = SENSOR_QUANTA,
                    samples: int = CELL_SAMPLES) -> Footprint:
    """The :class:`Footprint` of a radar of ``radar_range`` on cells of ``cell`` (world units)."""
    reach = math.ceil(radar_range / cell) + 1
    reach_z = min(reach, max(nz - 1, 0))
    span, span_z = np.arange(-reach, reach + 1), np.arange(-reach_z, reach_z + 1)
    offsets = np.stack(np.meshgrid(span, span, span_z, indexing="ij"), axis=-1).reshape(-1, 3)
    sensor = (np.arange(quanta) + 0.5) / quanta * cell
    sensors = np.stack(np.meshgrid(sensor, sensor, sensor, indexing="ij"), axis=-1).reshape(-1, 3)  # (Q^3,3)
    radius = max(radar_range - math.sqrt(3.0) * cell / (2 * quanta), 0.0)
    points = offsets[:, None, :] * cell + _cell_samples(cell, samples)[None]  # (W,S,3)
    fraction = np.empty((len(sensors), len(offsets)))
    for q, at in enumerate(sensors):
        fraction[q] = (np.sum((points - at) ** 2, axis=-1) <= radius ** 2).mean(axis=1)
    keep = fraction.max(axis=0) > 0
    return Footprint(offsets=offsets[keep], fraction=fraction[:, keep].reshape(quanta, quanta, quanta, -1),
                     quanta=quanta)


class TargetBelief:
    """The map of the module docstring for E worlds: ``p`` (E, nx, ny, nz), each world sums to 1."""

    def __init__(self, grid: BeliefGrid, prior: np.ndarray, n_envs: int, detection_prob: float,
                 radar_range: float, diffusion_variance: float) -> None:
        """prior (nx, ny, nz) >= 0 (normalised here); diffusion_variance per axis and step, world
        units^2 (0: static targets)."""
        self.grid = grid
        self.prior = np.asarray(prior, float) / max(float(np.sum(prior)), 1e-300)
        self.p = np.broadcast_to(self.prior, (n_envs, *grid.shape)).copy()
        self.detection_prob = float(detection_prob)
        self.rate = float(diffusion_variance) / (2.0 * grid.cell ** 2)
        self.footprint = radar_footprint(float(radar_range), grid.cell, grid.shape[2])
        self._strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1])
        self._offset_flat = self.footprint.offsets @ self._strides  # (W,)
        q = self.footprint.quanta
        self._miss_table = 1.0 - self.detection_prob * self.footprint.fraction.reshape(q ** 3, -1)  # (Q^3, W)

    def reset(self, rows: np.ndarray) -> None:
        """Back to the prior in the worlds ``rows`` (E,) bool or indices."""
        self.p[rows] = self.prior

    def predict(self, rows: np.ndarray | None = None) -> None:
        """The motion step (diffusion) in the worlds ``rows`` (default all)."""
        if self.rate <= 0:
            return
        if rows is None:
            diffuse(self.p, self.rate)
        else:
            sub = self.p[rows]
            self.p[rows] = diffuse(sub, self.rate)

    def miss_factors(self, sensor_pos: np.ndarray, sensing: np.ndarray) -> np.ndarray:
        """(E, N + 1) product over sensors of (1 - P_d f) per flat cell (the last column is a
        sink for footprint cells outside the grid). sensor_pos (E,S,3) world units, sensing (E,S)."""
        E, S = sensing.shape
        fp, g = self.footprint, self.grid
        shape = np.asarray(g.shape)
        scaled = sensor_pos / g.cell
        cell = np.clip(np.floor(scaled).astype(np.int64), 0, shape - 1)
        sub = np.clip(((scaled - cell) * fp.quanta).astype(np.int64), 0, fp.quanta - 1)
        row = (sub[..., 0] * fp.quanta + sub[..., 1]) * fp.quanta + sub[..., 2]  # (E,S) into the table
        miss = np.ones((E, g.n_cells + 1))
        rows = np.arange(E)[:, None]
        for s in range(S):
            e = np.flatnonzero(sensing[:, s])
            if e.size == 0:
                continue
            here = cell[e, s]  # (n,3)
            valid = np.ones((e.size, len(fp.offsets)), bool)
            for axis in range(3):
                at = here[:, axis: axis + 1] + fp.offsets[None, :, axis]
                valid &= (at >= 0) & (at < shape[axis])
            flat = np.where(valid, (here @ self._strides)[:, None] + self._offset_flat[None], g.n_cells)
            miss[rows[e], flat] *= self._miss_table[row[e, s]]
        return miss

    def observe(self, sensor_pos: np.ndarray, sensing: np.ndarray) -> None:
        """Negative information: the sensors (E,S,3) where ``sensing`` (E,S) swept and found
        nothing new (a find removes only the found target, see the module docstring)."""
        if not sensing.any():
            return
        miss = self.miss_factors(sensor_pos, sensing)[:, :-1].reshape(self.p.shape)
        apply_misses(self.p, miss)

    def exclude(self, rows: np.ndarray, keep: np.ndarray) -> None:
        """Condition the worlds ``rows`` (n,) on the target not being where ``keep`` (n, nx, ny, nz)
        in [0, 1] says it cannot be (1: possible)."""
        sub = self.p[rows]
        self.p[rows] = apply_misses(sub, keep)

    def exclude_cells(self, row: int, cells: np.ndarray, keep: np.ndarray) -> None:
        """:meth:`exclude` for one world ``row``, on the flat ``cells`` (K,) only (``keep`` (K,))."""
        flat = self.p[row].reshape(-1)
        flat[cells] *= keep
        total = flat.sum()
        if total > 1e-300:
            flat /= total

    def coarse_mass(self) -> np.ndarray:
        """(E, gx, gy, gz): the map summed over each visit-grid cell."""
        k = self.grid.per_coarse
        E = self.p.shape[0]
        nx, ny, nz = self.grid.shape
        if k == 1:
            return self.p.copy()
        return self.p.reshape(E, nx // k, k, ny // k, k, nz // k, k).sum(axis=(2, 4, 6))
