"""``lawnmower``: the coordinated boustrophedon sweep, one strip per UAV, with the obstacle detour.

The lanes come from :mod:`policy.baselines.sweep_plan` (spacing and altitude layers chosen from
the radar range, the detection probability and the space); the moves from
:mod:`policy.baselines.steering` (safe one-step look-ahead and a detour around sensed
obstacles, so the env's reflex of eq. 14 never has to reverse a move). Knowledge used: own
position, peers' positions and obstacles within radar range (see :mod:`policy.baselines.base`).
"""

from __future__ import annotations

import numpy as np

from policy.baselines.base import restarted_rows
from policy.baselines.steering import Steering, blocked_points, leg_displacement
from policy.baselines.sweep_plan import SweepPlan, can_fly, plan_sweep
from sim.env import SearchEnv


class Lawnmower:
    """Each UAV follows its looping waypoint plan; see the module docstring."""

    def __init__(self, margin: float | None = None, miss_prob: float = 1e-3) -> None:
        self.region_margin = margin
        self.miss_prob = miss_prob
        self.plan: SweepPlan | None = None

    def reset(self, env: SearchEnv) -> None:
        self.plan = plan_sweep(env.scenario, env.action_set, self.region_margin, self.miss_prob)
        self.steering = Steering(env)
        self.can_south = can_fly(env.action_set, (0.0, -1.0, 0.0))
        E, U = env.n_envs, env.n_uav
        self.index = np.zeros((E, U), np.int64)
        self.origin = np.broadcast_to(np.asarray(env.scenario.uav.starts, float), (E, U, 3)).copy()

    def _restart(self, env: SearchEnv, rows: np.ndarray) -> None:
        self.index[rows] = 0
        self.origin[rows] = np.asarray(env.scenario.uav.starts, float)
        self.steering.clear(rows)

    def _advance(self, rows_u: tuple[np.ndarray, np.ndarray]) -> None:
        """Move the UAVs at ``rows_u`` (env, uav index arrays) on to their next waypoint."""
        assert self.plan is not None
        e, u = rows_u
        self.origin[e, u] = self.plan.waypoints[u, self.index[e, u]]
        nxt = self.index[e, u] + 1
        self.index[e, u] = np.where(nxt >= self.plan.count[u], self.plan.wrap_to[u], nxt)

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        if self.plan is None:
            self.reset(env)
        assert self.plan is not None
        restarted = restarted_rows(env)
        if restarted.any():
            self._restart(env, restarted)
        pos = env.state.uav_pos
        uav = np.broadcast_to(np.arange(env.n_uav), self.index.shape)
        discrete = env.action_set.is_discrete
        for _ in range(3):  # legs can be shorter than a step: skip through them
            goal = self.plan.waypoints[uav, self.index]
            desired, arrived, passed, forward = leg_displacement(
                pos, self.origin, goal, env.scenario.uav.speed, discrete, self.can_south)
            arrived |= passed & blocked_points(env, goal)  # a waypoint inside an obstacle's keep-out
            if not arrived.any():
                break
            self._advance(np.nonzero(arrived))
        return self.steering.choose(env, desired, forward)
