"""Obstacle tracking from radar detections (Stone Soup style: predict, update, gate and
associate, initiate, delete), built on filterpy's KalmanFilter. See :mod:`.tracker`.

The agent sees a tracker only through :class:`Tracker` (:mod:`.protocol`) and picks one by
name with :func:`make_tracker` (:mod:`.registry`, where a new tracker is registered)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> the submodule that defines it. Loaded on first use (PEP 562), so that
#: importing the registry (the agent's ``--tracker`` choices) does not load filterpy and scipy.
_EXPORTS = {
    "Association": "association", "associate": "association", "gate_threshold": "association",
    "TrackerConfig": "config",
    "cv_process_noise": "models", "cv_transition": "models", "position_noise": "models",
    "ScanReport": "protocol", "Tracker": "protocol",
    "DEFAULT_TRACKER": "registry", "TRACKERS": "registry", "make_tracker": "registry",
    "CONFIRMED": "track", "DELETED": "track", "TENTATIVE": "track", "Track": "track", "TrackEstimate": "track",
    "ObstacleTracker": "tracker",
}

__all__ = [
    "CONFIRMED", "DEFAULT_TRACKER", "DELETED", "TENTATIVE", "TRACKERS", "Association", "ObstacleTracker",
    "ScanReport", "Track", "TrackEstimate", "Tracker", "TrackerConfig", "associate", "cv_process_noise",
    "cv_transition", "gate_threshold", "make_tracker", "position_noise",
]

if TYPE_CHECKING:
    from sitl_bridge.tracking.association import Association, associate, gate_threshold
    from sitl_bridge.tracking.config import TrackerConfig
    from sitl_bridge.tracking.models import cv_process_noise, cv_transition, position_noise
    from sitl_bridge.tracking.protocol import ScanReport, Tracker
    from sitl_bridge.tracking.registry import DEFAULT_TRACKER, TRACKERS, make_tracker
    from sitl_bridge.tracking.track import CONFIRMED, DELETED, TENTATIVE, Track, TrackEstimate
    from sitl_bridge.tracking.tracker import ObstacleTracker


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'sitl_bridge.tracking' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"sitl_bridge.tracking.{module}"), name)
    globals()[name] = value
    return value
