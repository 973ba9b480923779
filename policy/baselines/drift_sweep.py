"""``drift-sweep``: the lawnmower's team sweep, laid out for targets that wander (random walk).

The lawnmower (:mod:`policy.baselines.lawnmower`) lays its lanes out so that its passes,
together, see every point of the search region: on the ``large`` worlds two layers (1.8 and
4.2 units up on the step grid), each pass seeing about 73 % of the space's cross-section (the
row of lanes and the height). That is the least flight for targets that stay where they are. A
target that wanders (``moving-targets``: half the UAV speed, its heading turning every step) is
not where it was between two passes: what finds it is the share of the cross-section the pass
that meets it covers, and a target a pass misses is as likely to be missed by the next. The
drift layout (the ``drift`` pattern of :mod:`policy.baselines.sweep_plan`) flies every pass at
the layers that cover each lane's own column from floor to ceiling (on those worlds one layer at
mid-height, 86 % of the cross-section per pass), with lane ends one step from the end walls, and
flies the lanes back and forth. Everything else is the lawnmower's (follower, obstacle detour,
stall watchdog, re-planning after losses). It leaves the floor and the ceiling half-way between
lanes unseen for good, so it is no searcher for static targets there.

Measured (``swarmsearch bench search --scenario moving-targets --policy lawnmower --policy
bayes-search --policy drift-sweep ...``): the README's dynamic-worlds table. Knowledge used: as
the lawnmower.
"""

from __future__ import annotations

from policy.baselines.lawnmower import Lawnmower


class DriftSweep(Lawnmower):
    """The lawnmower with the ``drift`` lane layout (module docstring)."""

    def __init__(self, stall_steps: int = 8) -> None:
        super().__init__(stall_steps=stall_steps, pattern="drift")
