"""``--policy lawnmower`` for a deployed agent: the lawnmower baseline's lanes, flown by one UAV.

The learned policies are trained for a team size (``large.npz``: 8 UAVs); a scenario with more
starts (``swarm32``) still needs a searcher that flies through the agent's decision path
(observation -> policy -> safety layer -> setpoint), so that what a swarm of that size costs
can be measured. :class:`LaneSweepPolicy` is that searcher: UAV i follows its own strip of
the lawnmower's plan (:func:`policy.baselines.sweep_plan.plan_sweep`, the same lanes the
``lawnmower`` baseline flies in ``swarmsearch eval``), leg by leg with the baseline's
:func:`~policy.baselines.steering.leg_displacement`, looping at the end of the sweep. It reads
only its own position, decoded from the observation's ``own_pos`` slice
(:mod:`sim.observation`: ``position / size * 2 - 1``), so it is an ordinary
:class:`~sitl_bridge.agent.decision.Policy`. What it does not do: the baseline's obstacle
detour (:class:`~policy.baselines.steering.Steering`, which reads the simulator's state); the
agent's safety layer does the avoiding, and a waypoint the reflex keeps it from counts as
reached once the UAV has passed level with it (``stall_steps`` decisions without progress).
"""

from __future__ import annotations

import numpy as np

from policy.baselines.steering import leg_displacement
from policy.baselines.sweep_plan import can_fly, plan_sweep
from sim.actions import action_set_for, nearest_discrete_action
from sim.observation import observation_layout
from sim.scenario import Scenario

#: Policy names the agent resolves to :class:`LaneSweepPolicy` instead of a policy file.
SWEEP_POLICY_NAMES = ("lawnmower",)


class LaneSweepPolicy:
    """UAV ``uav``'s looping lawnmower lanes over ``scenario``; see the module docstring."""

    def __init__(self, scenario: Scenario, uav: int, stall_steps: int = 8) -> None:
        self.scenario = scenario
        self.uav = uav
        self.action_set = action_set_for(scenario.uav.action_set)
        plan = plan_sweep(scenario, self.action_set)
        self.waypoints = plan.waypoints[uav, : int(plan.count[uav])]
        self.wrap_to = int(plan.wrap_to[uav])
        self.index = 0
        self.origin = np.asarray(scenario.uav.starts[uav], float)
        self.can_south = can_fly(self.action_set, (0.0, -1.0, 0.0))
        self.stall_steps = stall_steps
        self._best_remaining = np.inf
        self._stalled = 0
        self._own = observation_layout(scenario).slice("own_pos")
        self._size = np.asarray(scenario.space.size, float)

    def position(self, obs: np.ndarray) -> np.ndarray:
        """Own position (3,) world units from the observation's ``own_pos`` slice."""
        return (np.asarray(obs, float)[self._own] + 1.0) * 0.5 * self._size

    def _advance(self) -> None:
        self.origin = self.waypoints[self.index].copy()
        self.index = self.wrap_to if self.index + 1 >= len(self.waypoints) else self.index + 1
        self._best_remaining, self._stalled = np.inf, 0

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        """The action (an index of the scenario's action set, or a (3,) velocity) toward the
        current waypoint; ``greedy``, ``rng`` and ``agent_index`` are ignored (deterministic,
        and the UAV was fixed at construction)."""
        pos = self.position(obs)[None, None]
        speed = self.scenario.uav.speed
        for _ in range(3):  # skip legs already flown (they can be short)
            goal = self.waypoints[self.index][None, None]
            leg = leg_displacement(pos, self.origin[None, None], goal, speed, self.action_set.is_discrete,
                                   self.can_south)
            stuck = self._stalled >= self.stall_steps and bool(leg.passed[0, 0])
            if not (leg.arrived[0, 0] or stuck):
                break
            self._advance()
        remaining = float(leg.remaining[0, 0])
        self._stalled = 0 if remaining < self._best_remaining - 1e-6 else self._stalled + 1
        self._best_remaining = min(self._best_remaining, remaining)
        desired = leg.desired[0, 0]
        if self.action_set.is_discrete:
            return np.asarray(nearest_discrete_action(self.action_set, desired[None])[0], np.int64)
        return desired.astype(np.float32)


def is_sweep_policy(name: str | None) -> bool:
    """Whether ``--policy name`` names the deployed lawnmower rather than a policy file."""
    return name in SWEEP_POLICY_NAMES
