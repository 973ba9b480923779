"""One track: a filterpy KalmanFilter plus its bookkeeping, and the predict / update steps.

Timestamps are data: a track holds the time its state refers to (``stamp_s``), and
:func:`predict` moves it to a given time, rebuilding F and Q from the delta.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter

from sitl_bridge.tracking.models import (
    DIM_X,
    DIM_Z,
    H_POSITION,
    cv_process_noise,
    cv_transition,
    position_noise,
)

TENTATIVE = "tentative"
CONFIRMED = "confirmed"
DELETED = "deleted"


@dataclass(frozen=True)
class TrackEstimate:
    """A track's state at ``stamp_s`` (local NED): pos_m (3,), vel_m_s (3,), pos_cov_m2 (3, 3),
    radius_m, status (tentative | confirmed)."""

    track_id: int
    stamp_s: float
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    pos_cov_m2: np.ndarray
    radius_m: float
    status: str

    @property
    def confirmed(self) -> bool:
        return self.status == CONFIRMED


@dataclass
class Track:
    """Filter state and management counters of one obstacle track.

    hits_window: hit (True) / miss (False) per scan since creation, last ``window`` scans.
    """

    track_id: int
    kf: KalmanFilter
    stamp_s: float
    created_s: float
    radius_m: float
    window: int
    status: str = TENTATIVE
    hits: int = 1
    scans: int = 1
    consecutive_misses: int = 0
    radius_samples: int = 0
    hits_window: deque[bool] = field(default_factory=deque)

    def record(self, hit: bool) -> None:
        """Count one scan in which this track was (hit) or was not (miss) detected."""
        self.scans += 1
        self.hits += int(hit)
        self.consecutive_misses = 0 if hit else self.consecutive_misses + 1
        self.hits_window.append(hit)
        while len(self.hits_window) > self.window:
            self.hits_window.popleft()

    def observe_radius(self, radius_m: float | None) -> None:
        """Running mean of the reported radii (the default stays until one is reported)."""
        if radius_m is None:
            return
        self.radius_samples += 1
        if self.radius_samples == 1:
            self.radius_m = radius_m
        else:
            self.radius_m += (radius_m - self.radius_m) / self.radius_samples

    def estimate(self) -> TrackEstimate:
        return _estimate(self, self.kf.x[:, 0], self.kf.P, self.stamp_s)


def _estimate(track: Track, x: np.ndarray, P: np.ndarray, stamp_s: float) -> TrackEstimate:
    return TrackEstimate(track_id=track.track_id, stamp_s=stamp_s, pos_m=x[0:3].copy(),
                         vel_m_s=x[3:6].copy(), pos_cov_m2=P[0:3, 0:3].copy(),
                         radius_m=track.radius_m, status=track.status)


def new_filter(pos_m: np.ndarray, pos_sigma_m: float, vel_m_s: np.ndarray | None,
               vel_sigma_m_s: float) -> KalmanFilter:
    """A KalmanFilter initiated from one detection: position from the measurement with its
    noise, velocity from the measured one if given, else zero, with ``vel_sigma_m_s``."""
    kf = KalmanFilter(dim_x=DIM_X, dim_z=DIM_Z)
    kf.x = np.zeros((DIM_X, 1))
    kf.x[0:3, 0] = pos_m
    if vel_m_s is not None:
        kf.x[3:6, 0] = vel_m_s
    kf.P = np.diag([pos_sigma_m**2] * 3 + [vel_sigma_m_s**2] * 3)
    kf.H = H_POSITION.copy()
    kf.R = position_noise(pos_sigma_m)
    return kf


def predict(track: Track, t_s: float, accel_psd_m2_s3: float) -> None:
    """Move the track's state to time ``t_s`` (no-op when ``t_s <= track.stamp_s``)."""
    dt_s = t_s - track.stamp_s
    if dt_s <= 0.0:
        return
    track.kf.predict(F=cv_transition(dt_s), Q=cv_process_noise(dt_s, accel_psd_m2_s3))
    track.stamp_s = t_s


def predicted(track: Track, t_s: float, accel_psd_m2_s3: float) -> TrackEstimate:
    """The track's state extrapolated to ``t_s`` without changing the track (times before
    the track's own stamp give its current state)."""
    dt_s = t_s - track.stamp_s
    if dt_s <= 0.0:
        return track.estimate()
    x, P = track.kf.get_prediction(F=cv_transition(dt_s), Q=cv_process_noise(dt_s, accel_psd_m2_s3))
    return _estimate(track, x[:, 0], P, t_s)


def innovation(track: Track, z_m: np.ndarray, sigma_m: float) -> tuple[float, np.ndarray]:
    """Squared Mahalanobis distance of a position measurement from the track's (already
    predicted) state, and its innovation covariance S (3, 3)."""
    x, P = track.kf.x[:, 0], track.kf.P
    y = z_m - x[0:3]
    S = P[0:3, 0:3] + position_noise(sigma_m)
    return float(y @ np.linalg.solve(S, y)), S


def update(track: Track, z_m: np.ndarray, sigma_m: float) -> None:
    """Kalman update with a position measurement z_m (3,) of 1-sigma noise ``sigma_m``."""
    track.kf.update(np.asarray(z_m, dtype=float).reshape(DIM_Z, 1), R=position_noise(sigma_m), H=H_POSITION)
