"""Which peers the team has lost, as one agent learns it from the swarm bus.

A peer is lost

- for good, when a team message from it says ``status = "failsafe"`` (an agent whose vehicle
  failed says so once before it leaves: :class:`sitl_bridge.agent.runner.AgentRunner`), as in
  the simulator, where a failed or crashed UAV never comes back
  (:func:`policy.baselines.base.lost_uavs`);
- until it is heard of again, when its liveliness token goes away
  (:class:`sitl_bridge.bus.session.SwarmBus`: at once when its session closes, after zenoh's
  lease when its process dies or its link is cut). A token that appears again (the link
  restored after a partition, a restarted agent) makes it a member again: it is flying and
  searching, and the team plans with it.

Every other UAV of the scenario, heard yet or not, counts as a member. Pure: no zenoh, no clock.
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
        self._failed: set[int] = set()
        self._unheard: set[int] = set()

    @property
    def lost(self) -> frozenset[int]:
        return frozenset(self._failed | self._unheard)

    def _is_peer(self, uav: int) -> bool:
        return uav != self.own_uav and 0 <= uav < self.n_uav

    def note_liveliness(self, uav: int, alive: bool) -> bool:
        """A peer's liveliness token appeared (``alive``) or went away; True if that changes the
        team: the peer is newly lost, or back (it had not failed)."""
        if not self._is_peer(uav) or uav in self._failed:
            return False
        if alive:
            if uav not in self._unheard:
                return False
            self._unheard.discard(uav)
            return True
        if uav in self._unheard:
            return False
        self._unheard.add(uav)
        return True

    def note_status(self, uav: int, status: str) -> bool:
        """A peer's team message said ``status``; True if that makes it newly lost (for good)."""
        if status != FAILED_STATUS or not self._is_peer(uav) or uav in self._failed:
            return False
        newly = uav not in self._unheard
        self._failed.add(uav)
        self._unheard.discard(uav)
        return newly

    def members(self) -> np.ndarray:
        """(n_uav,) bool: the UAVs still searching (this one always among them)."""
        out = np.ones(self.n_uav, bool)
        out[list(self.lost)] = False
        return out
