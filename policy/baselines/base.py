"""The controller interface shared by baselines and trained policies, and what a baseline may know.

A controller drives every UAV of every world of a batched :class:`sim.env.SearchEnv`:

- ``reset(env)`` is called after ``env.reset()`` (a fresh batch of episodes);
- ``act(env, obs)`` returns the actions for ``env.step``: (E, U) int64 indices into the env's
  discrete action set, or (E, U, 3) float world units per step for ``continuous``.

Worlds that auto-reset start a new episode with ``env.state.step == 0``; controllers that keep
per-episode memory clear those rows themselves (see :func:`restarted_rows`).

Deployment knowledge (binding for baselines): a baseline may read ``env.state``, but only what
the team could know in flight: its own and its peers' positions and last displacements
(``uav_pos``, ``uav_vel``, ``uav_active``, shared over the bus), the team visit grid
``visits``, which targets were found (``target_found``, never ``target_pos``), and obstacles
whose surface lies within ``radar_range`` of some active UAV of the team (position, velocity and
radius; baselines read them exact, where a deployed agent uses its tracked radar returns).
:func:`sensed_obstacles` is the one place that applies this rule.

Lost peers (attrition): :func:`lost_uavs` is the one place a baseline learns that a UAV of its
team is gone, crashed (``uav_active`` False) or failed (``state.uav_failed`` (E,U) bool, the
field the attrition world provides; absent in worlds without failures). When the world models
limited radio, this is where "heard of the loss" replaces "the loss happened".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from sim.actions import ActionSet
from sim.env import SearchEnv
from sim.scenario import Scenario
from sim.state import WorldState
from sim.world import obstacle_surface_distance


class TeamWorld(Protocol):
    """What the shared steering reads of a batch of worlds (:func:`sensed_obstacles`,
    :class:`policy.baselines.steering.Steering`): a :class:`~sim.env.SearchEnv` is one; the
    deployed lawnmower's view of its own UAV and tracked obstacles
    (:class:`sitl_bridge.agent.sweep_policy.OwnView`) is another."""

    scenario: Scenario
    action_set: ActionSet
    n_envs: int
    n_uav: int
    state: WorldState


@runtime_checkable
class Controller(Protocol):
    """Anything that picks actions for a batched SearchEnv (see the module docstring)."""

    def reset(self, env: SearchEnv) -> None:
        """Forget everything: a new batch of episodes starts (called after ``env.reset()``)."""

    def act(self, env: SearchEnv, obs: np.ndarray) -> np.ndarray:
        """Actions (E, U) int64, or (E, U, 3) float for the continuous set, from obs (E, U, D)."""


@dataclass(frozen=True)
class SensedObstacles:
    """Obstacles as the team knows them this step (E = worlds, O = obstacle slots).

    predicted_pos (E,O,3): position expected after the coming world step (position + last
    displacement), world units; radius (E,O); seen_by (E,U,O) bool: within radar range of that
    UAV; known (E,O) bool: seen by some active UAV of the team (shared over the bus).
    """

    predicted_pos: np.ndarray
    radius: np.ndarray
    seen_by: np.ndarray
    known: np.ndarray


def sensed_obstacles(env: TeamWorld) -> SensedObstacles:
    """The obstacles within radar range of each active UAV, with a one-step position forecast."""
    st = env.state
    surface = obstacle_surface_distance(st.uav_pos, st.obstacle_pos, st.obstacle_radius)
    seen_by = (surface <= env.scenario.uav.radar_range) & st.uav_active[..., None]
    return SensedObstacles(predicted_pos=st.obstacle_pos + st.obstacle_vel, radius=st.obstacle_radius,
                           seen_by=seen_by, known=seen_by.any(axis=1))


#: The WorldState field of planned UAV failures (attrition worlds): (E,U) bool, True once failed.
UAV_FAILED_FIELD = "uav_failed"


def lost_uavs(env: SearchEnv) -> np.ndarray:
    """(E,U) bool: UAVs the team has lost, crashed or failed (see the module docstring).

    Reads ``state.uav_failed`` when the world has it (:data:`UAV_FAILED_FIELD`), so baselines
    written today re-plan in attrition worlds without a change."""
    st = env.state
    lost = ~np.asarray(st.uav_active, bool)
    failed = getattr(st, UAV_FAILED_FIELD, None)
    if failed is not None:
        lost = lost | np.asarray(failed, bool)
    return lost


def restarted_rows(env: SearchEnv) -> np.ndarray:
    """(E,) bool: worlds at the first step of an episode (fresh or auto-reset)."""
    return np.asarray(env.state.step) == 0
