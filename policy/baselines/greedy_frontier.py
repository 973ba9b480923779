"""``greedy-frontier``: each UAV heads for the nearest least-visited reachable cell of the team grid.

Knowledge used (see :mod:`policy.baselines.base`): the team visit grid ``state.visits``, own
and peer positions, and obstacles within the team's radar range.

Each UAV keeps its goal cell until it enters it, somebody else visits it (its count changed),
it turns out unreachable (its centre lies in a known obstacle's keep-out of
``avoid_distance + margin`` beyond the surface, or, for sets without a -y move, the cell lies
wholly south of the UAV), and then picks anew: among reachable cells not already the goal of
another UAV, those of the least visit count, the nearest (Euclidean, cell centre) of those,
ties to the lowest flat cell index. UAVs pick in index order, so the choice is deterministic.
Moves and the obstacle detour come from :mod:`policy.baselines.steering`.
"""

from __future__ import annotations

import numpy as np

from policy.baselines.base import restarted_rows
from policy.baselines.cells import blocked_cells, cell_centres
from policy.baselines.steering import Steering, leg_displacement
from policy.baselines.sweep_plan import can_fly
from sim.env import SearchEnv
from sim.world import cell_index


class GreedyFrontier:
    """See the module docstring."""

    def __init__(self, margin: float = 0.1) -> None:
        self.margin = float(margin)
        self.goal: np.ndarray | None = None

    def reset(self, env: SearchEnv) -> None:
        space = env.scenario.space
        size = np.asarray(space.size, float)
        self.centres, self.cell_top_y, self.strides = cell_centres(env.scenario)
        self._count_weight = float(np.sum(size ** 2)) + 1.0  # above any squared distance in the space
        self.can_south = can_fly(env.action_set, (0.0, -1.0, 0.0))
        self.steering = Steering(env, margin=self.margin)
        E, U = env.n_envs, env.n_uav
        self.goal = np.full((E, U), -1, np.int64)
        self.goal_count = np.zeros((E, U), np.int64)
        self.origin = env.state.uav_pos.copy()

    def _blocked_cells(self, env: SearchEnv) -> np.ndarray:
        """(E,G) bool: cell centres inside a known obstacle's keep-out (:func:`blocked_cells`)."""
        return blocked_cells(env, self.centres, self.strides, self.margin)

    def _pick(self, env: SearchEnv, u: int, rows: np.ndarray, counts: np.ndarray, blocked: np.ndarray) -> None:
        """Choose new goals for UAV ``u`` in the worlds ``rows`` (E,) bool: least count, then
        nearest, then lowest index (one lexicographic key)."""
        assert self.goal is not None
        e = np.flatnonzero(rows)
        pos = env.state.uav_pos[e, u]
        eligible = ~blocked[e]
        others = np.delete(self.goal[e], u, axis=1)
        rr, cc = np.nonzero(others >= 0)
        eligible[rr, others[rr, cc]] = False
        if not self.can_south:
            eligible &= self.cell_top_y[None, :] > pos[:, 1:2] + 1e-6
        diff = self.centres[None] - pos[:, None]
        dist2 = np.einsum("egk,egk->eg", diff, diff)
        key = np.where(eligible, counts[e] * self._count_weight + dist2, np.inf)
        pick = np.argmin(key, axis=1)
        self.goal[e, u] = np.where(eligible.any(axis=1), pick, -1)
        self.goal_count[e, u] = counts[e, pick]
        self.origin[e, u] = pos

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        if self.goal is None:
            self.reset(env)
        assert self.goal is not None
        st = env.state
        restarted = restarted_rows(env)
        self.goal[restarted] = -1
        self.steering.clear(restarted)
        E, U = self.goal.shape
        counts = st.visits.reshape(E, -1).astype(np.int64)
        blocked = self._blocked_cells(env)
        own = cell_index(st.uav_pos, env.scenario.space.cell_size, env.scenario.space.grid_shape) @ self.strides
        goal = np.maximum(self.goal, 0)
        rows = np.arange(E)[:, None]
        stale = (self.goal < 0) | (own == self.goal) | (counts[rows, goal] != self.goal_count) | blocked[rows, goal]
        if not self.can_south:
            stale |= self.cell_top_y[goal] <= st.uav_pos[..., 1] + 1e-6
        stale &= st.uav_active
        for u in range(U):
            if stale[:, u].any():
                self._pick(env, u, stale[:, u], counts, blocked)
        target = np.where(self.goal[..., None] >= 0, self.centres[np.maximum(self.goal, 0)], st.uav_pos)
        leg = leg_displacement(st.uav_pos, self.origin, target, env.scenario.uav.speed,
                               env.action_set.is_discrete, self.can_south, cross_track=False)
        return self.steering.choose(env, leg.desired)
