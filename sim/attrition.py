"""Planned UAV failures (issue 12, scenario table ``[attrition]``, :class:`sim.scenario.Attrition`).

At each reset every world draws which UAVs fail and when (:func:`draw_failure_steps`); the
state keeps the plan in ``uav_failure_step`` (E,U) int32, -1 for a UAV that does not fail.
A UAV whose failure step s has come (``state.step == s`` at the start of a step, i.e. after it
flew s steps) and which is still flying fails (:func:`fail_due_uavs`, step 0 of
:func:`sim.world.step_world`): ``uav_failed`` turns True and ``uav_active`` False for the rest of
the episode. Like a crashed UAV it never moves again, its radar and visits stop, it earns no
reward, and peers, the peer reflex and the collision checks ignore it; unlike a crash it is not
a collision. The episode still succeeds when the survivors find every target within T.

The plan is the world's truth (what the autopilot server needs to fail the vehicle at that
time); a searcher that plays fair reads only ``uav_failed`` (or ``info["failed"]``).
"""

from __future__ import annotations

import numpy as np

from sim.scenario import Scenario
from sim.state import WorldState

#: ``uav_failure_step`` of a UAV that does not fail this episode.
NO_FAILURE = -1


def draw_failure_steps(scenario: Scenario, n_worlds: int, rng: np.random.Generator) -> np.ndarray:
    """The failure plan of ``n_worlds`` new episodes: (n_worlds, U) int32 steps, -1 for UAVs that
    do not fail. Random draws (none without ``[attrition]`` or with at most 0 failures): with
    ``n_failures_max``, first (n,) int64 failure counts in [n_failures, n_failures_max]; then
    (n, U) float64 uniforms whose k smallest pick the failing UAVs (k the most that fail), then
    (n, k) int64 steps in the window, of which each world keeps its count's first."""
    plan = np.full((n_worlds, scenario.n_uav), NO_FAILURE, np.int32)
    attrition = scenario.attrition
    if attrition is None or attrition.max_failures == 0 or n_worlds == 0:
        return plan
    k = attrition.max_failures
    counts = None if attrition.n_failures_max is None else rng.integers(
        attrition.n_failures, attrition.n_failures_max + 1, size=n_worlds)
    who = np.argsort(rng.random((n_worlds, scenario.n_uav)), axis=1, kind="stable")[:, :k]
    first, last = attrition.window_steps(scenario.episode.time_limit_steps)
    when = rng.integers(first, last + 1, size=(n_worlds, k)).astype(np.int32)
    if counts is not None:  # the worlds failing fewer than k keep the first of their picks
        when[np.arange(k)[None, :] >= counts[:, None]] = NO_FAILURE
    np.put_along_axis(plan, who, when, axis=1)
    return plan


def fail_due_uavs(state: WorldState) -> np.ndarray:
    """Fail, in place, the flying UAVs whose failure step has come. Returns them, (E,U) bool."""
    due = state.uav_failure_step == state.step[:, None]
    due &= state.uav_active
    if due.any():
        state.uav_failed |= due
        state.uav_active &= ~due
    return due
