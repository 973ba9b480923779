"""The agent's obstacle path: radar scans into a :class:`~sitl_bridge.tracking.Tracker`, its
tracks out as the safety layer's and the observation's :class:`ObstacleEstimate` list.

Local NED metres, m/s and swarm seconds throughout. The tracker is given (any
:class:`~sitl_bridge.tracking.protocol.Tracker`; ``swarmsearch agent --tracker`` picks one
through :func:`sitl_bridge.tracking.make_tracker`): nothing here knows which one it is.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl_bridge.agent.safety import ObstacleEstimate
from sitl_bridge.bus.messages import RadarMessage
from sitl_bridge.tracking.protocol import ScanReport, Tracker


class TrackedObstacles:
    """One UAV's obstacles as its tracker sees them.

    radar_range_m: the UAV's radar range (a track beyond it is not missed by a scan);
    default_radius_m: the radius given to a track whose detections never stated one.
    """

    def __init__(self, tracker: Tracker, radar_range_m: float, default_radius_m: float) -> None:
        self.tracker = tracker
        self.radar_range_m = radar_range_m
        self.default_radius_m = default_radius_m

    def ingest(self, radar: RadarMessage, sensor_pos_m: Sequence[float] | np.ndarray) -> ScanReport | None:
        """One radar scan taken at ``radar.stamp_s`` from ``sensor_pos_m`` (3,) NED m."""
        return self.tracker.ingest(radar, sensor_pos_m=sensor_pos_m, sensor_range_m=self.radar_range_m)

    def estimates(self, now_s: float) -> list[ObstacleEstimate]:
        """The confirmed tracks predicted to swarm time ``now_s``: centre (3,) m, velocity
        (3,) m/s NED and radius m."""
        return [ObstacleEstimate(np.asarray(tr.pos_m, dtype=float), np.asarray(tr.vel_m_s, dtype=float),
                                 tr.radius_m if tr.radius_m is not None else self.default_radius_m)
                for tr in self.tracker.predict_to(now_s)]

    def confirmed(self) -> int:
        """How many confirmed tracks the tracker holds now."""
        return len(self.tracker.tracks())
