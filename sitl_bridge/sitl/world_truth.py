"""The scenario's moving world (obstacles and targets) in continuous time, for the server.

The simulator moves obstacles and targets once per scenario step (``step_s`` seconds) with
:func:`sim.world.move_world_objects`, the first step of :func:`sim.world.step_world`; the server ticks far
more often, so positions in between are interpolated linearly from the step before to the
step after (exact at step boundaries; each step's motion is straight). The layout comes from
:func:`sim.layout.reset_worlds` with the seeded Generator (random layouts are drawn once), and
with it the episode's planned UAV failures (:meth:`ScenarioWorld.failure_steps`).

Frames: the world state is in world units; :meth:`ScenarioWorld.obstacles_ned_m` and friends
give local NED metres and m/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sim.geo import ned_m_to_world, world_to_ned_m
from sim.layout import reset_worlds
from sim.scenario import Scenario
from sim.state import WorldState, allocate_state
from sim.world import move_world_objects


class ScenarioWorld:
    """One world of ``scenario`` advanced in seconds (a :class:`~.fleet.WorldTruth`)."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.scenario, self.rng = scenario, rng
        self.mpu, self.step_s = scenario.space.meters_per_unit, scenario.space.step_s
        self._size = np.asarray(scenario.space.size, dtype=np.float64)
        self.state = allocate_state(scenario, 1)
        reset_worlds(scenario, self.state, np.array([0]), rng)
        self._obstacle_prev = self.state.obstacle_pos[0].copy()
        self._target_prev = self.state.target_pos[0].copy()
        self._move_one_step()
        self._elapsed_s = 0.0
        self.time_s = 0.0
        self.target_found = np.zeros(self.n_targets, dtype=bool)

    def failure_steps(self) -> np.ndarray:
        """(U,) int32: the step at which each UAV of the scenario fails this episode, -1 for
        none: the plan :func:`sim.attrition.draw_failure_steps` drew at the reset (all -1
        without ``[attrition]``)."""
        return self.state.uav_failure_step[0].copy()

    @property
    def n_obstacles(self) -> int:
        return self.state.obstacle_pos.shape[1]

    @property
    def n_targets(self) -> int:
        return self.state.target_pos.shape[1]

    def _move_one_step(self) -> None:
        move_world_objects(self._size, self.state, self.rng, self.scenario.uav.avoid_distance)

    def observe_vehicles(self, pos_ned_m: np.ndarray, flying: np.ndarray) -> None:
        """Tell the world where the vehicles are: ``pos_ned_m`` (N, 3) local NED metres in the
        scenario frame, ``flying`` (N,) bool. Evasive targets (:mod:`sim.evasion`) flee the flying
        ones at the next step boundary, as in the env; other motions ignore them."""
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(-1, 3)
        self.state.uav_pos = ned_m_to_world(pos, self.mpu)[None]
        self.state.uav_active = np.asarray(flying, dtype=bool).reshape(1, -1)

    def advance(self, dt_s: float) -> None:
        """Move the world on by ``dt_s`` seconds."""
        self.time_s += dt_s
        self._elapsed_s += dt_s
        while self._elapsed_s >= self.step_s:
            self._elapsed_s -= self.step_s
            self._obstacle_prev = self.state.obstacle_pos[0].copy()
            self._target_prev = self.state.target_pos[0].copy()
            self._move_one_step()

    def _now(self, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        return prev + (nxt - prev) * (self._elapsed_s / self.step_s)

    def obstacle_pos_world(self) -> np.ndarray:
        """(O, 3) obstacle centres now, world units."""
        return self._now(self._obstacle_prev, self.state.obstacle_pos[0])

    def obstacle_vel_world(self) -> np.ndarray:
        """(O, 3) obstacle velocities now, world units per step."""
        return self.state.obstacle_pos[0] - self._obstacle_prev

    def target_pos_world(self) -> np.ndarray:
        """(T, 3) target positions now, world units."""
        return self._now(self._target_prev, self.state.target_pos[0])

    def obstacles_ned_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(centres (O, 3) NED m, radii (O,) m) now."""
        return world_to_ned_m(self.obstacle_pos_world(), self.mpu), self.state.obstacle_radius[0] * self.mpu

    def obstacle_vel_ned_m_s(self) -> np.ndarray:
        return world_to_ned_m(self.obstacle_vel_world(), self.mpu) / self.step_s

    def targets_ned_m(self) -> np.ndarray:
        return world_to_ned_m(self.target_pos_world(), self.mpu)

    def sensing_state(self, uav_pos_world: np.ndarray, uav_active: np.ndarray) -> WorldState:
        """A one-world WorldState with these UAVs (N, 3) and the world as it is now, for
        :func:`sim.sensing.sense_obstacles`."""
        return dataclasses.replace(
            self.state, uav_pos=uav_pos_world[None], uav_active=uav_active[None],
            uav_vel=np.zeros_like(uav_pos_world)[None], obstacle_pos=self.obstacle_pos_world()[None],
            obstacle_vel=self.obstacle_vel_world()[None], target_pos=self.target_pos_world()[None])
