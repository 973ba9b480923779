"""``pooled-sweep``: the lawnmower's team sweep with its lanes pooled over the team, for worlds
where UAVs are lost (``attrition``).

The lawnmower (:mod:`policy.baselines.lawnmower`) gives every UAV a strip of the same width and
lays each strip's lanes out on its own: on the ``large`` worlds one lane per 5-unit strip at two
layers (16 passes). Laid out over the whole width instead, the search region needs fewer passes
in all: 12 lanes 3.25 units apart at one layer at mid-height see every point of it (a lane's
radar reaches the floor and ceiling 1.6 units to each side). 12 lanes over 8 UAVs are dealt 1,
2, 1, 2, ... along the row (:func:`policy.baselines.sweep_plan.dealt_lanes`): the busiest UAVs
fly two passes, as in the lawnmower, and every other UAV one, so the team has a pass per
one-lane UAV to spare. That spare is what a lost UAV's unswept lanes need: they go to the
survivors whose strips are next to it, weighed by how much each has left
(:mod:`policy.baselines.lane_handover`), and the one-lane neighbours have the least. The
layout is the ``pooled`` pattern of :mod:`policy.baselines.sweep_plan`: the passes that the
busiest UAV flies come first, then the passes in all, so a world where pooling saves nothing
gets the lawnmower's layers back. Everything else is the lawnmower's (follower, obstacle
detour, stall watchdog, handover and loops after losses).

Measured (``swarmsearch bench search --scenario attrition --policy lawnmower --policy
pooled-sweep ...``): the README's dynamic-worlds table. Knowledge used: as the lawnmower.
"""

from __future__ import annotations

from policy.baselines.lawnmower import Lawnmower


class PooledSweep(Lawnmower):
    """The lawnmower with the ``pooled`` lane layout (module docstring)."""

    def __init__(self, stall_steps: int = 8) -> None:
        super().__init__(stall_steps=stall_steps, pattern="pooled")
