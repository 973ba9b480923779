"""Obstacle tracking from radar detections (Stone Soup style: predict, update, gate and
associate, initiate, delete), built on filterpy's KalmanFilter. See :mod:`.tracker`.

The agent sees a tracker only through :class:`Tracker` (:mod:`.protocol`) and picks one by
name with :func:`make_tracker` (:mod:`.registry`, where a new tracker is registered)."""

from sitl_bridge.tracking.association import Association, associate, gate_threshold
from sitl_bridge.tracking.config import TrackerConfig
from sitl_bridge.tracking.models import cv_process_noise, cv_transition, position_noise
from sitl_bridge.tracking.protocol import ScanReport, Tracker
from sitl_bridge.tracking.registry import DEFAULT_TRACKER, TRACKERS, make_tracker
from sitl_bridge.tracking.track import CONFIRMED, DELETED, TENTATIVE, Track, TrackEstimate
from sitl_bridge.tracking.tracker import ObstacleTracker

__all__ = [
    "CONFIRMED", "DEFAULT_TRACKER", "DELETED", "TENTATIVE", "TRACKERS", "Association", "ObstacleTracker",
    "ScanReport", "Track", "TrackEstimate", "Tracker", "TrackerConfig", "associate", "cv_process_noise",
    "cv_transition", "gate_threshold", "make_tracker", "position_noise",
]
