"""Obstacle tracking from radar detections (Stone Soup style: predict, update, gate and
associate, initiate, delete), built on filterpy's KalmanFilter. See :mod:`.tracker`."""

from sitl_bridge.tracking.association import Association, associate, gate_threshold
from sitl_bridge.tracking.config import TrackerConfig
from sitl_bridge.tracking.models import cv_process_noise, cv_transition, position_noise
from sitl_bridge.tracking.track import CONFIRMED, DELETED, TENTATIVE, Track, TrackEstimate
from sitl_bridge.tracking.tracker import ObstacleTracker, ScanReport

__all__ = [
    "CONFIRMED", "DELETED", "TENTATIVE", "Association", "ObstacleTracker", "ScanReport", "Track",
    "TrackEstimate", "TrackerConfig", "associate", "cv_process_noise", "cv_transition",
    "gate_threshold", "position_noise",
]
