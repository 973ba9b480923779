"""Which peers the team has lost, as one agent learns it from the swarm bus.

A peer is lost, for good, when

- a team message from it says ``status = "failsafe"`` (an agent whose vehicle failed says so
  once before it leaves: :class:`sitl_bridge.agent.runner.AgentRunner`), or
- its liveliness token goes away (:class:`sitl_bridge.bus.session.SwarmBus`: at once when its
  session closes, after zenoh's lease when its process dies).

As in the simulator, where a failed or crashed UAV never comes back
(:func:`policy.baselines.base.lost_uavs`), a lost peer stays lost: a token that appears again (a
restarted agent) does not make it a member again. Taking a returned peer back, with the lanes
planned again over the whole team, was tried and flew two UAVs head-on down one lane in the
60 s partition test (``tests/sitl_bridge/faults/test_partition.py``, ``cut-60s``): each agent
planned at the moment it saw the token return, the cut one from positions of its peers a
minute old, and they split the strips differently. A rejoin needs the members to agree on the
positions they plan from first. Every other UAV of the scenario, heard yet or
not, counts as a member. Pure: no zenoh, no clock.
"""

from __future__ import annotations

import numpy as np

#: The team status of an agent whose vehicle failed (one of the bus schema's ``TEAM_STATUSES``).
FAILED_STATUS = "failsafe"


class TeamLosses:
    """The lost peers of UAV ``own_uav`` in a team of ``n_uav`` (see the module docstring)."""

    def __init__(self, n_uav: int, own_uav: int) -> None:
        if not 0 <= own_uav < n_uav:
            raise ValueError(f"own_uav {own_uav} is not a UAV of a team of {n_uav}")
        self.n_uav, self.own_uav = n_uav, own_uav
        self._lost: set[int] = set()

    @property
    def lost(self) -> frozenset[int]:
        return frozenset(self._lost)

    def _lose(self, uav: int) -> bool:
        if uav == self.own_uav or not 0 <= uav < self.n_uav or uav in self._lost:
            return False
        self._lost.add(uav)
        return True

    def note_liveliness(self, uav: int, alive: bool) -> bool:
        """A peer's liveliness token appeared (``alive``) or went away; True if it is newly lost."""
        return False if alive else self._lose(uav)

    def note_status(self, uav: int, status: str) -> bool:
        """A peer's team message said ``status``; True if that makes it newly lost."""
        return status == FAILED_STATUS and self._lose(uav)

    def members(self) -> np.ndarray:
        """(n_uav,) bool: the UAVs still searching (this one always among them)."""
        out = np.ones(self.n_uav, bool)
        out[list(self._lost)] = False
        return out
