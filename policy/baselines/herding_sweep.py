"""``herding-sweep``: the lawnmower's team sweep, laid out to corner targets that flee.

The lawnmower (:mod:`policy.baselines.lawnmower`) lays its lanes out for the least flight that
sees every point of the search region once, for targets that stay where they are. A target that
senses a UAV and flies away from it (``evasive``: it senses 1.5 units beyond the radar and flees
at 0.8 x the UAV speed) is pushed ahead of the team's row of lanes and away from its altitude,
and ends up where the row's radar reaches least: against the floor or the ceiling half-way
between two lanes, pinned against the end wall the row flies toward. The coverage layout misses
exactly those corners (on ``evasive`` by 0.08 units), so the fleeing targets sit in them while
the row passes. The herding layout (:func:`policy.baselines.sweep_plan.choose_whole_space_geometry`,
the ``herding`` pattern) places the layers and lane ends so that the radar reaches every corner
of the whole space, walls included; the row then pushes each fleeing target into a corner it
sees. Everything else is the lawnmower's: the lanes flown back and forth, the obstacle detour,
the stall watchdog, the lanes planned again over the survivors after a loss.

Measured (``swarmsearch bench search --scenario evasive --policy lawnmower --policy
herding-sweep ...``): see the README's dynamic-worlds table. Knowledge used: as the lawnmower.
"""

from __future__ import annotations

from policy.baselines.lawnmower import Lawnmower


class HerdingSweep(Lawnmower):
    """The lawnmower with the ``herding`` lane layout (module docstring). With an action set
    that cannot fly south (``paper5``) it flies the lawnmower's own plan, and says so."""

    def __init__(self, stall_steps: int = 8) -> None:
        super().__init__(stall_steps=stall_steps, pattern="herding")
