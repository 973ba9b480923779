"""Track management: initiation, confirmation (M of N) and deletion."""

from __future__ import annotations

from collections import deque

import numpy as np

from sitl_bridge.bus.messages import RadarDetection
from sitl_bridge.tracking.config import TrackerConfig
from sitl_bridge.tracking.track import CONFIRMED, DELETED, TENTATIVE, Track, new_filter


def initiate(track_id: int, det: RadarDetection, stamp_s: float, config: TrackerConfig) -> Track:
    """A tentative track from one unassociated detection (its first hit)."""
    vel = None if det.vel_ned_m_s is None else np.asarray(det.vel_ned_m_s, dtype=float)
    vel_sigma = config.init_vel_sigma_m_s
    if vel is not None and det.vel_sigma_m_s is not None:
        vel_sigma = det.vel_sigma_m_s
    elif vel is not None:
        vel = None  # a velocity without a stated noise is not trusted
    estimator = new_filter(np.asarray(det.pos_ned_m, dtype=float), det.pos_sigma_m, vel, vel_sigma, config)
    track = Track(track_id=track_id, filter=estimator, stamp_s=stamp_s, created_s=stamp_s,
                  radius_m=config.default_radius_m, window=config.confirm_window,
                  hits_window=deque([True]))
    track.observe_radius(det.radius_m)
    if config.confirm_hits == 1:
        track.status = CONFIRMED
    return track


def confirm(track: Track, config: TrackerConfig) -> bool:
    """Promote a tentative track with M hits in its last N scans; True if it was promoted."""
    if track.status == TENTATIVE and sum(track.hits_window) >= config.confirm_hits:
        track.status = CONFIRMED
        return True
    return False


def should_delete(track: Track, config: TrackerConfig) -> str | None:
    """Why the track should go (None to keep it): ``unconfirmed`` (N scans without M hits),
    ``misses`` (K consecutive misses of a confirmed track) or ``uncertain`` (position
    standard deviation beyond ``max_pos_sigma_m``)."""
    if track.status == TENTATIVE and track.scans >= config.confirm_window:
        return "unconfirmed"
    if track.status == CONFIRMED and track.consecutive_misses >= config.delete_misses:
        return "misses"
    if float(np.max(np.diag(track.filter.P)[0:3])) > config.max_pos_sigma_m**2:
        return "uncertain"
    return None


def delete(track: Track) -> None:
    track.status = DELETED
