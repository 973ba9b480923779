"""The trackers ``swarmsearch agent --tracker NAME`` can pick, by name.

A new tracker is one new module in this package with a class that satisfies
:class:`~sitl_bridge.tracking.protocol.Tracker`, plus one entry in :data:`TRACKERS` (the
name, and a function from the scenario-fitted :class:`TrackerConfig` to a fresh tracker);
the agent's ``--tracker`` choices come from this table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the trackers (filterpy, scipy) load when one is made, not when the names are listed
    from sitl_bridge.tracking.config import TrackerConfig
    from sitl_bridge.tracking.protocol import Tracker

TrackerFactory = Callable[["TrackerConfig"], "Tracker"]


def _imm(config: TrackerConfig) -> Tracker:
    """Interacting multiple models: constant velocity from quiet to manoeuvre (filterpy IMM)."""
    from sitl_bridge.tracking.tracker import ObstacleTracker

    return ObstacleTracker(dataclasses.replace(config, model="imm"))


def _cv(config: TrackerConfig) -> Tracker:
    """One constant-velocity Kalman filter per track."""
    from sitl_bridge.tracking.tracker import ObstacleTracker

    return ObstacleTracker(dataclasses.replace(config, model="cv"))


#: name -> factory; the first entry is the default.
TRACKERS: dict[str, TrackerFactory] = {"imm": _imm, "cv": _cv}
DEFAULT_TRACKER = next(iter(TRACKERS))


def describe_tracker(name: str) -> str:
    """The first line of tracker ``name``'s factory docstring, for ``--help``."""
    doc = (TRACKERS[name].__doc__ or name).strip().splitlines()[0]
    return (doc[:1].lower() + doc[1:]).rstrip(".")


def make_tracker(name: str, config: TrackerConfig) -> Tracker:
    """A fresh tracker called ``name`` in :data:`TRACKERS`, set up with ``config``.

    Raises ValueError naming the known trackers when ``name`` is not one of them.
    """
    try:
        factory = TRACKERS[name]
    except KeyError:
        raise ValueError(f"unknown tracker {name!r} (known: {', '.join(TRACKERS)})") from None
    return factory(config)
