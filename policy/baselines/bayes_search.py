"""``bayes-search``: probabilistic search over a target-probability map with motion diffusion.

What it is based on (classic search theory): Koopman's detection theory (B. O. Koopman,
*Search and Screening*, 1946/1980: detection probability per look, negative information),
L. D. Stone, *Theory of Optimal Search* (1975: the posterior of an undetected target and
effort placed where it buys the most detection), and F. Bourgault, T. Furukawa and
H. F. Durrant-Whyte, "Coordinated decentralized search for a lost target in a Bayesian world"
(IROS 2003: per-vehicle probability maps, the motion model's prediction step, a shared map
from exchanged observations, and each vehicle flying toward the most detection per effort).

The map (:mod:`policy.baselines.target_belief`): the probability that an unfound target is in
each cell of a grid finer than the visit grid, prior uniform over where the scenario places
targets (the random layout's region, less the ``clearance`` around the UAV starts), then each
step: diffusion by the scenario's target-motion model (:func:`target_motion_model`: static
targets do not diffuse; random walks diffuse with the walk's variance per step; evasive
targets get the same random walk, a model mismatch: they flee, the map assumes they wander),
and negative information from every active UAV's radar sweep (``P_d`` =
``sensing.target_detection_prob``, range ``uav.radar_range``). While targets are static, a
sensed static obstacle also removes the ball of radius ``radius + clearance`` around it (the
random layout keeps targets that far from obstacles).

The team shares one map: with perfect comms every UAV's map is the team's, as a zenoh
deployment sees it. :meth:`BayesSearch.sweeps_heard` is the one place that says whose sweeps
reach the map; a limited-radio world restricts it there.

The decision (each step, in UAV index order): a UAV keeps its goal cell (a visit-grid cell)
until the expected detection there has halved since it chose it, it reached the cell, the cell
became unreachable (centre inside a known obstacle's keep-out, or south of a UAV that cannot
fly south), or it took three times its estimated travel. Then it picks the reachable cell of
the highest expected detection per step of travel, ``M(c) / (1 + steps(u, c))``: ``M(c)`` the
probability mass the radar would detect in one look from the cell's centre (the map pooled
per visit cell, against a kernel of P_d times the share of each cell within range), steps the
axis-move (L1) or straight (continuous) distance over the speed. Deconfliction: the mass the
other UAVs' current goals will take (``1 - P_d f`` around each goal) is removed from the map a
UAV values, so two UAVs do not chase the same peak; earlier UAVs pick first. Moves and the
obstacle detour come from :mod:`policy.baselines.steering`.

Knowledge used (see :mod:`policy.baselines.base`): own and peer positions, activity and lost
flags, obstacles within the team's radar range, which targets were found; never target
positions.
"""

from __future__ import annotations

import math

import numpy as np

from policy.baselines.base import lost_uavs, restarted_rows, sensed_obstacles
from policy.baselines.cells import blocked_cells, cell_centres
from policy.baselines.steering import Steering, leg_displacement
from policy.baselines.sweep_plan import can_fly, search_region
from policy.baselines.target_belief import (
    BeliefGrid,
    TargetBelief,
    ball_complement,
    belief_grid,
    region_fraction,
    target_motion_model,
)
from sim.env import SearchEnv
from sim.scenario import Scenario
from sim.world import cell_index

#: Footprint cells below this share of the largest detection weight are left out of the valuation.
LOOK_WEIGHT_FLOOR = 0.05


def target_prior(scenario: Scenario, grid: BeliefGrid) -> np.ndarray:
    """(nx, ny, nz): where the scenario places targets, uniform (see the module docstring)."""
    lo, hi = search_region(scenario)
    rl = scenario.random_layout
    clearance = rl.clearance if (scenario.layout == "random" and rl is not None) else 0.0
    return region_fraction(grid, lo, hi, np.asarray(scenario.uav.starts, float), clearance)


class BayesSearch:
    """See the module docstring. ``keep_fraction``: a goal is kept while its expected detection
    stays above this share of its value when chosen; ``margin``: obstacle keep-out margin (world
    units); ``look_steps``: the steps a look costs in ``M(c) / (look_steps + travel steps)``.
    The defaults were the strongest of those tried on ``large`` and its moving-target variant."""

    def __init__(self, keep_fraction: float = 0.5, margin: float = 0.1, look_steps: float = 1.0) -> None:
        self.keep_fraction = float(keep_fraction)
        self.look_steps = float(look_steps)
        self.margin = float(margin)
        self.goal: np.ndarray | None = None

    # ----------------------------------------------------------------- set-up
    def reset(self, env: SearchEnv) -> None:
        scenario = env.scenario
        space = scenario.space
        self.grid = belief_grid(scenario)
        self.motion, variance = target_motion_model(scenario)
        self.static_targets = variance <= 0
        self.belief = TargetBelief(self.grid, target_prior(scenario, self.grid), env.n_envs,
                                   scenario.sensing.target_detection_prob, scenario.uav.radar_range, variance)
        self.coarse_shape = space.grid_shape
        self.centres, self.cell_top_y, self.strides = cell_centres(scenario)
        self._look_kernel()
        self.can_south = can_fly(env.action_set, (0.0, -1.0, 0.0))
        self.steering = Steering(env, margin=self.margin)
        E, U = env.n_envs, env.n_uav
        self.goal = np.full((E, U), -1, np.int64)
        self.goal_value = np.zeros((E, U))
        self.goal_age = np.zeros((E, U), np.int64)
        self.goal_budget = np.zeros((E, U), np.int64)
        self.origin = env.state.uav_pos.copy()
        self.sensing = np.zeros((E, U), bool)
        self.excluded = np.zeros((E, scenario.n_obstacles), bool)
        self.clearance = (scenario.random_layout.clearance
                          if scenario.layout == "random" and scenario.random_layout is not None else None)

    # ----------------------------------------------------------------- the map
    def sweeps_heard(self, env: SearchEnv) -> np.ndarray:
        """(E,U) bool: the UAVs whose radar sweep of the last step reaches the team map. With
        perfect comms, every UAV that was searching during that step (active, not lost)."""
        del env
        return self.sensing

    def _exclude_static_obstacles(self, env: SearchEnv, fresh: np.ndarray) -> None:
        """While targets are static: remove the ball the layout keeps free around each newly
        sensed static obstacle (radius + clearance), in the worlds not ``fresh``."""
        if self.clearance is None or not self.static_targets or env.scenario.n_obstacles == 0:
            return
        obs = sensed_obstacles(env)
        still = np.all(env.state.obstacle_vel == 0.0, axis=-1)
        new = obs.known & still & ~self.excluded & ~fresh[:, None]
        for e, o in zip(*np.nonzero(new), strict=True):
            cells, keep = ball_complement(self.grid, env.state.obstacle_pos[e, o],
                                          float(env.state.obstacle_radius[e, o]) + self.clearance)
            self.belief.exclude_cells(int(e), cells, keep)
        self.excluded |= new

    def _update_map(self, env: SearchEnv, fresh: np.ndarray) -> None:
        """Prediction then negative information for the last step (worlds not ``fresh``)."""
        if fresh.any():
            self.belief.reset(fresh)
            self.excluded[fresh] = False
        old = ~fresh
        if old.any():
            self.belief.predict(None if old.all() else old)
            heard = self.sweeps_heard(env) & old[:, None]
            self.belief.observe(env.state.uav_pos, heard)
        self._exclude_static_obstacles(env, fresh)

    # ----------------------------------------------------------------- valuation
    def _look_kernel(self) -> None:
        """The radar footprint of a UAV at a visit cell's centre on the map's grid: ``look_offsets``
        (W,3) fine-cell offsets from the fine cell ``c * k + look_base`` of visit cell c, and
        ``look_weight`` (W,) = P_d times the share of each within range: the map's own sweep
        model, so hovering at a goal drains the value it was chosen for. Cells under
        :data:`LOOK_WEIGHT_FLOOR` of the largest weight are left out of the valuation (about
        half the cells, under 1 % of the weight)."""
        fp, k = self.belief.footprint, self.grid.per_coarse
        base = k / 2.0
        self.look_base = math.floor(base)
        q = min(int((base - self.look_base) * fp.quanta), fp.quanta - 1)
        weight = self.belief.detection_prob * fp.fraction[q, q, q]
        keep = weight >= LOOK_WEIGHT_FLOOR * weight.max()
        self.look_offsets = fp.offsets[keep]
        self.look_weight = weight[keep].astype(np.float32)
        self.pad = np.abs(fp.offsets).max(axis=0)
        self.padded_shape = tuple(int(n) for n in np.asarray(self.grid.shape) + 2 * self.pad)
        coarse = np.stack(np.unravel_index(np.arange(len(self.centres)), self.coarse_shape), axis=-1)
        anchor = coarse * k + self.look_base + self.pad
        strides = np.array([self.padded_shape[1] * self.padded_shape[2], self.padded_shape[2], 1])
        # (G,W) into the padded map; the flat index is linear in the offset, so no (G,W,3) table
        self.look_index = (anchor @ strides)[:, None] + (self.look_offsets @ strides)[None]
        # Shifts (Nn, 3) to the visit cells whose footprints can overlap a cell's (:meth:`_neighbours`).
        span = np.minimum(np.ceil(2 * self.pad / k).astype(np.int64), np.asarray(self.coarse_shape) - 1)
        axes = [np.arange(-a, a + 1) for a in span]
        self.neighbour_shifts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    def _neighbours(self, cells: np.ndarray) -> np.ndarray:
        """(m, Nn) flat visit cells whose footprints can overlap those of ``cells`` (m,), clipped
        into the grid (repeats at the walls). Computed for the few goals that need it: a table
        for every cell was (G, Nn), 15.5 MB on ``swarm32`` and 47 MB while it was built."""
        coarse = np.stack(np.unravel_index(cells, self.coarse_shape), axis=-1)  # (m,3)
        near = np.clip(coarse[:, None, :] + self.neighbour_shifts[None], 0, np.asarray(self.coarse_shape) - 1)
        return near @ self.strides

    def _padded(self, p: np.ndarray) -> np.ndarray:
        """The map p (E, nx, ny, nz) zero-padded by the footprint reach, worlds last and flat:
        (padded cells, E) float32 (the valuation's layout: its loops run over the worlds)."""
        px, py, pz = self.pad
        nx, ny, nz = self.grid.shape
        out = np.zeros((*self.padded_shape, len(p)), np.float32)
        out[px: px + nx, py: py + ny, pz: pz + nz] = p.transpose(1, 2, 3, 0)
        return out.reshape(-1, len(p))

    def _look_value(self, padded: np.ndarray) -> np.ndarray:
        """(n, G): the mass one look from each visit cell's centre would detect, from padded map
        columns (padded cells, n)."""
        gx, gy, gz = self.coarse_shape
        k, n = self.grid.per_coarse, padded.shape[1]
        grid = padded.reshape(*self.padded_shape, n)
        out = np.zeros((gx, gy, gz, n), np.float32)
        term = np.empty_like(out)
        b = self.look_base + self.pad
        for (dx, dy, dz), w in zip(self.look_offsets, self.look_weight, strict=True):
            x, y, z = b[0] + dx, b[1] + dy, b[2] + dz
            np.multiply(grid[x: x + gx * k: k, y: y + gy * k: k, z: z + gz * k: k], w, out=term)
            out += term
        return out.reshape(-1, n).T

    def _goal_value(self, padded: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(E,U): one look's detection at each UAV's goal cell (0 without a goal)."""
        E = goal.shape[0]
        idx = self.look_index[np.maximum(goal, 0)]  # (E,U,W)
        value = padded[idx, np.arange(E)[:, None, None]] @ self.look_weight
        return np.where(goal >= 0, value, 0.0)

    def _claim(self, padded: np.ndarray, columns: np.ndarray, goal: np.ndarray) -> None:
        """Remove, in place, what one look at cells ``goal`` (m,) takes from padded map columns ``columns`` (m,)."""
        padded[self.look_index[goal], columns[:, None]] *= 1.0 - self.look_weight

    def _steps_to(self, pos: np.ndarray, discrete: bool, speed: float) -> np.ndarray:
        """(n, G) travel steps from positions (n,3) to every visit cell's centre."""
        diff = self.centres[None] - pos[:, None]
        dist = np.abs(diff).sum(axis=-1) if discrete else np.linalg.norm(diff, axis=-1)
        return dist / speed

    def _choose(self, env: SearchEnv, u: int, rows: np.ndarray, value: np.ndarray, blocked: np.ndarray) -> None:
        """New goals for UAV ``u`` in the worlds ``rows`` (n,) from the look values (n, G) it sees."""
        assert self.goal is not None
        pos = env.state.uav_pos[rows, u]
        steps = self._steps_to(pos, env.action_set.is_discrete, env.scenario.uav.speed)
        eligible = ~blocked[rows] & (value > 0)
        if not self.can_south:
            eligible &= self.cell_top_y[None, :] > pos[:, 1:2] + 1e-6
        score = np.where(eligible, value / (self.look_steps + steps), -np.inf)
        pick = np.argmax(score, axis=1)
        has = eligible.any(axis=1)
        self.goal[rows, u] = np.where(has, pick, -1)
        travel = steps[np.arange(len(rows)), pick]
        self.goal_budget[rows, u] = np.ceil(3.0 * travel).astype(np.int64) + 10
        self.goal_age[rows, u] = 0
        self.origin[rows, u] = pos

    def _pick(self, env: SearchEnv, stale: np.ndarray, padded: np.ndarray, blocked: np.ndarray) -> None:
        """New goals for the ``stale`` (E,U) UAVs, in UAV index order, each valuing the map less
        what the other UAVs' goals (kept ones and those picked before it) will detect."""
        assert self.goal is not None
        rows = np.flatnonzero(stale.any(axis=1))
        if rows.size == 0:
            return
        claimed = padded[:, rows]
        for v in range(stale.shape[1]):
            has = self.goal[rows, v] >= 0
            if has.any():
                self._claim(claimed, np.flatnonzero(has), self.goal[rows[has], v])
        value = self._look_value(claimed)
        stale_r = stale[rows]
        for u in range(stale.shape[1]):
            sel = np.flatnonzero(stale_r[:, u])
            if sel.size == 0:
                continue
            self._choose(env, u, rows[sel], value[sel], blocked)
            goal = self.goal[rows[sel], u]
            later = stale_r[sel, u + 1:].any(axis=1) & (goal >= 0)
            if later.any():  # the later pickers see this goal's claim: revalue the cells around it
                s, g = sel[later], goal[later]
                self._claim(claimed, s, g)
                near = self._neighbours(g)  # (m, Nn)
                value[s[:, None], near] = claimed[self.look_index[near], s[:, None, None]] @ self.look_weight

    # ----------------------------------------------------------------- act
    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        if self.goal is None:
            self.reset(env)
        assert self.goal is not None
        st = env.state
        fresh = restarted_rows(env)
        self.goal[fresh] = -1
        self.steering.clear(fresh)
        self._update_map(env, fresh)
        lost = lost_uavs(env)
        self.sensing = ~lost
        padded = self._padded(self.belief.p)
        E = env.n_envs
        blocked = blocked_cells(env, self.centres, self.strides, self.margin)
        own = cell_index(st.uav_pos, env.scenario.space.cell_size, env.scenario.space.grid_shape) @ self.strides
        goal = np.maximum(self.goal, 0)
        rows = np.arange(E)[:, None]
        now = self._goal_value(padded, self.goal)
        self.goal_age += 1
        stale = (self.goal < 0) | (own == self.goal) | blocked[rows, goal]
        stale |= now < self.keep_fraction * self.goal_value
        stale |= self.goal_age > self.goal_budget
        if not self.can_south:
            stale |= self.cell_top_y[goal] <= st.uav_pos[..., 1] + 1e-6
        stale &= ~lost
        self.goal[stale] = -1
        self.goal[lost] = -1
        self._pick(env, stale, padded, blocked)
        self.goal_value = np.where(stale, self._goal_value(padded, self.goal), self.goal_value)
        target = np.where(self.goal[..., None] >= 0, self.centres[np.maximum(self.goal, 0)], st.uav_pos)
        leg = leg_displacement(st.uav_pos, self.origin, target, env.scenario.uav.speed,
                               env.action_set.is_discrete, self.can_south, cross_track=False)
        return self.steering.choose(env, leg.desired)
