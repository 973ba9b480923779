"""``lawnmower``: the coordinated boustrophedon sweep, one strip per UAV, with the obstacle detour.

The lanes come from :mod:`policy.baselines.sweep_plan` (spacing and altitude layers chosen from
the radar range, the detection probability and the space); the moves from
:mod:`policy.baselines.steering` (safe one-step look-ahead and a detour around sensed
obstacles, so the env's reflex of eq. 14 never has to reverse a move). A waypoint inside a known
obstacle's keep-out counts as reached once the UAV is level with it. A watchdog catches the
one trap the detour leaves: cross-track corrections that keep leading back into an obstacle's
shadow. When a UAV has not gained along its leg for ``stall_steps`` steps it flies the plain
along-leg move (detouring as needed) for ``stall_steps`` steps before correcting again.
Knowledge used: own position, peers' positions and obstacles within radar range (see
:mod:`policy.baselines.base`).

Dynamic worlds. The plan loops: at the end of its sweep a UAV flies it back in reverse, and so
on, for as long as the episode lasts (targets that move into swept ground are met again). When
the team loses a UAV (:func:`policy.baselines.base.lost_uavs`: crashed, or failed in an
attrition world), the rest of its first sweep is handed to the survivors whose strips are next
to it, each flying its share after its own first sweep, and the loops that follow the first
sweeps are planned again over the survivors (:func:`policy.baselines.lane_handover.after_losses`):
no survivor loses the progress it made, and the loops cover the whole space again.
"""

from __future__ import annotations

import logging

import numpy as np

from policy.baselines.base import lost_uavs, restarted_rows
from policy.baselines.lane_handover import TeamPlan, after_losses, team_plan
from policy.baselines.steering import LegCommand, Steering, blocked_points, leg_displacement
from policy.baselines.sweep_plan import FALLBACK_WARNING, SweepPlan, can_fly, check_pattern, pattern_flown, plan_sweep
from sim.env import SearchEnv

logger = logging.getLogger(__name__)


class Lawnmower:
    """Each UAV follows its looping waypoint plan; see the module docstring. ``pattern`` is the
    lanes' layout (:data:`policy.baselines.sweep_plan.SWEEP_PATTERNS`): ``coverage`` for the
    lawnmower, ``herding`` for :class:`policy.baselines.herding_sweep.HerdingSweep`, ``drift`` for
    :class:`policy.baselines.drift_sweep.DriftSweep`."""

    def __init__(self, margin: float | None = None, miss_prob: float = 1e-3, stall_steps: int = 8,
                 pattern: str = "coverage") -> None:
        check_pattern(pattern)
        self.region_margin = margin
        self.miss_prob = miss_prob
        self.pattern = pattern
        self._said_fallback = False
        self.stall_steps = int(stall_steps)
        self.plan: SweepPlan | None = None

    def reset(self, env: SearchEnv) -> None:
        if pattern_flown(self.pattern, env.action_set) != self.pattern and not self._said_fallback:
            self._said_fallback = True  # once per controller, not once per evaluation batch
            logger.warning(FALLBACK_WARNING, self.pattern, env.scenario.uav.action_set, env.scenario.name)
        self.scenario, self.action_set = env.scenario, env.action_set
        self.plan = plan_sweep(env.scenario, env.action_set, self.region_margin, self.miss_prob, pattern=self.pattern)
        self.steering = Steering(env)
        self.can_south = can_fly(env.action_set, (0.0, -1.0, 0.0))
        shape = (env.n_envs, env.n_uav)
        self.index = np.zeros(shape, np.int64)
        self.origin = np.broadcast_to(np.asarray(env.scenario.uav.starts, float), shape + (3,)).copy()
        self.best_remaining = np.full(shape, np.inf)
        self.stalled = np.zeros(shape, np.int64)
        self.forward_only = np.zeros(shape, np.int64)
        # Per-world plans (E,U,K,3), (E,U), (E,U): every world flies the team plan until it loses a UAV.
        self.waypoints = np.broadcast_to(self.plan.waypoints, (env.n_envs, *self.plan.waypoints.shape)).copy()
        self.count = np.broadcast_to(self.plan.count, shape).copy()
        self.wrap_to = np.broadcast_to(self.plan.wrap_to, shape).copy()
        self.lost = np.zeros(shape, bool)
        self.team: list[TeamPlan | None] = [None] * env.n_envs  # a world's plan once it changed

    def _restart(self, env: SearchEnv, rows: np.ndarray) -> None:
        assert self.plan is not None
        self.index[rows] = 0
        self.origin[rows] = np.asarray(env.scenario.uav.starts, float)
        self.steering.clear(rows)
        self.best_remaining[rows], self.stalled[rows], self.forward_only[rows] = np.inf, 0, 0
        K = self.plan.waypoints.shape[1]
        self.waypoints[rows] = self.plan.waypoints[:, -1:]  # the padding repeats the last waypoint
        self.waypoints[rows, :, :K] = self.plan.waypoints
        self.count[rows], self.wrap_to[rows], self.lost[rows] = self.plan.count, self.plan.wrap_to, False
        for e in np.flatnonzero(rows):
            self.team[e] = None

    def _team_plan(self, env: SearchEnv, e: int) -> TeamPlan:
        """World ``e``'s current plan (the team plan from the scenario's starts until it changed)."""
        assert self.plan is not None
        plan = self.team[e]
        return team_plan(self.plan, np.asarray(env.scenario.uav.starts, float), 0) if plan is None else plan

    def _set_plan(self, e: int, plan: TeamPlan) -> None:
        """World ``e`` flies ``plan`` from now on (the UAVs' progress in it is the caller's)."""
        self.team[e] = plan
        K = max(len(w) for w in plan.waypoints)
        if self.waypoints.shape[2] < K:  # grow every world's padding with its last waypoint
            pad = np.repeat(self.waypoints[:, :, -1:], K - self.waypoints.shape[2], axis=2)
            self.waypoints = np.concatenate([self.waypoints, pad], axis=2)
        for u, w in enumerate(plan.waypoints):
            self.waypoints[e, u, : len(w)] = w
            self.waypoints[e, u, len(w):] = w[-1]
            self.count[e, u], self.wrap_to[e, u] = len(w), plan.wrap_to[u]

    def _replan_after_losses(self, env: SearchEnv) -> None:
        """Hand each newly lost UAV's unswept lanes over and plan the loops again over the
        survivors (module docstring; :func:`policy.baselines.lane_handover.after_losses`)."""
        lost = lost_uavs(env)
        for e in np.flatnonzero((lost & ~self.lost).any(axis=1)).tolist():
            step, speed, survivors = int(env.state.step[e]), env.scenario.uav.speed, ~lost[e]
            newly = np.flatnonzero(lost[e] & ~self.lost[e]).tolist()
            before = self._team_plan(env, e)
            self._set_plan(e, after_losses(before, newly, env.state.uav_pos[e], survivors, step, speed,
                                           self._sweep_from))
            for h in np.flatnonzero(survivors & (self.index[e] >= np.asarray(before.cycle_end))).tolist():
                self._new_leg(env, e, h, before.cycle_end[h])  # past its first sweep: on to the new loop
            logger.debug("world %d lost UAVs %s at step %d: lanes handed over, loops planned again", e, newly, step)
        self.lost = lost

    def _sweep_from(self, starts: np.ndarray, members: np.ndarray) -> SweepPlan:
        """The team's sweep over ``members`` (U,) bool from ``starts`` (U, 3), this controller's layout."""
        assert self.plan is not None
        return plan_sweep(self.scenario, self.action_set, self.region_margin, self.miss_prob, starts=starts,
                          members=members, pattern=self.pattern)

    def _new_leg(self, env: SearchEnv, e: int, u: int, index: int) -> None:
        """UAV ``u`` of world ``e`` flies on from where it is toward waypoint ``index``."""
        self.index[e, u], self.origin[e, u] = index, env.state.uav_pos[e, u]
        self.best_remaining[e, u], self.stalled[e, u], self.forward_only[e, u] = np.inf, 0, 0
        self.steering.clear((np.arange(env.n_envs) == e)[:, None] & (np.arange(env.n_uav) == u))

    def _advance(self, arrived: np.ndarray) -> None:
        """Move the UAVs where ``arrived`` (E,U) on to their next waypoint, on a fresh leg."""
        e, u = np.nonzero(arrived)
        self.origin[e, u] = self.waypoints[e, u, self.index[e, u]]
        nxt = self.index[e, u] + 1
        self.index[e, u] = np.where(nxt >= self.count[e, u], self.wrap_to[e, u], nxt)
        self.steering.clear(arrived)
        self.best_remaining[arrived], self.stalled[arrived], self.forward_only[arrived] = np.inf, 0, 0

    def _leg(self, env: SearchEnv) -> LegCommand:
        """The current leg's command, after skipping the legs already flown (they can be short)."""
        rows = np.arange(env.n_envs)[:, None]
        uav = np.broadcast_to(np.arange(env.n_uav), self.index.shape)
        for _ in range(3):
            goal = self.waypoints[rows, uav, self.index]
            leg = leg_displacement(env.state.uav_pos, self.origin, goal, env.scenario.uav.speed,
                                   env.action_set.is_discrete, self.can_south)
            arrived = leg.arrived | (leg.passed & blocked_points(env, goal))
            if not arrived.any():
                break
            self._advance(arrived)
        return leg

    def _watchdog(self, leg: LegCommand) -> np.ndarray:
        """(E,U) bool: UAVs that should fly the plain along-leg move this step."""
        gained = leg.remaining < self.best_remaining - 1e-6
        self.best_remaining = np.minimum(self.best_remaining, leg.remaining)
        self.stalled = np.where(gained, 0, self.stalled + 1)
        start = (self.stalled >= self.stall_steps) & (self.forward_only == 0)
        self.forward_only = np.where(start, self.stall_steps, np.maximum(self.forward_only - 1, 0))
        return self.forward_only > 0

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        del obs
        if self.plan is None:
            self.reset(env)
        restarted = restarted_rows(env)
        if restarted.any():
            self._restart(env, restarted)
        self._replan_after_losses(env)
        leg = self._leg(env)
        forward_only = self._watchdog(leg) & np.linalg.norm(leg.forward, axis=-1).astype(bool)
        desired = np.where(forward_only[..., None], leg.forward, leg.desired)
        return self.steering.choose(env, desired, leg.forward)
