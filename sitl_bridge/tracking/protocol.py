"""What the agent needs of an obstacle tracker: the :class:`Tracker` protocol.

The agent's runner (:mod:`sitl_bridge.agent.runner`, through
:class:`sitl_bridge.agent.obstacles.TrackedObstacles`) calls exactly these methods, from its
decision-loop thread only. :class:`~sitl_bridge.tracking.tracker.ObstacleTracker` (the IMM
tracker over filterpy) is the default implementation; :mod:`sitl_bridge.tracking.registry`
names the implementations ``swarmsearch agent --tracker`` can pick.

Frames and units: local NED metres, m/s and seconds on the swarm clock (the radar message's
``stamp_s``); no tracker reads a clock of its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from sitl_bridge.bus.messages import RadarMessage
from sitl_bridge.tracking.track import TrackEstimate


@dataclass(frozen=True)
class ScanReport:
    """What one scan did: counts, and the ids of tracks confirmed / deleted (with why)."""

    stamp_s: float
    detections: int
    associated: int
    initiated: int
    refused_initiations: int
    confirmed_ids: tuple[int, ...]
    deleted: tuple[tuple[int, str], ...]


@runtime_checkable
class Tracker(Protocol):
    """An obstacle tracker as the agent uses it (see the module docstring for frames)."""

    def ingest(self, msg: RadarMessage, sensor_pos_m: Sequence[float] | np.ndarray | None = None,
               sensor_range_m: float | None = None) -> ScanReport | None:
        """Take one radar message: its ``kind == "obstacle"`` detections measured at
        ``msg.stamp_s`` (targets are the team's business, not the tracker's).

        sensor_pos_m: (3,) local NED metres of the radar (the UAV) at the scan, and
        sensor_range_m its range in metres: a track out of range is not missed by this scan.
        Either may be None (every track counts as in view). Returns what the scan did, or
        None when the scan was refused (e.g. older than the last one taken).
        """
        ...

    def tracks(self, confirmed_only: bool = True) -> list[TrackEstimate]:
        """The live tracks at their own last stamp; only confirmed ones unless told."""
        ...

    def predict_to(self, t_s: float, confirmed_only: bool = True) -> list[TrackEstimate]:
        """The live tracks extrapolated to swarm time ``t_s`` (s), without changing them:
        ``pos_m`` (3,) NED m, ``vel_m_s`` (3,) NED m/s, ``radius_m`` m (None: unknown)."""
        ...
