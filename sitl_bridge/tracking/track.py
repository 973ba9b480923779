"""One track: its state estimator (:mod:`.filters`: a filterpy KalmanFilter or IMM) plus its
bookkeeping, and the predict / update steps.

Timestamps are data: a track holds the time its state refers to (``stamp_s``), and
:func:`predict` moves it to a given time, rebuilding F, Q (and the IMM's switching matrix)
from the delta.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sitl_bridge.tracking.config import TrackerConfig
from sitl_bridge.tracking.filters import CVFilter, IMMFilter, TrackFilter
from sitl_bridge.tracking.lean_imports import IMMEstimator, KalmanFilter
from sitl_bridge.tracking.models import DIM_X, measurement_model

TENTATIVE = "tentative"
CONFIRMED = "confirmed"
DELETED = "deleted"


@dataclass(frozen=True)
class TrackEstimate:
    """A track's state at ``stamp_s`` (local NED): pos_m (3,), vel_m_s (3,), pos_cov_m2 (3, 3),
    radius_m, status (tentative | confirmed); state_cov (6, 6): the covariance of
    [pos_m, vel_m_s] (m^2, m^2/s, m^2/s^2); mode_probs (n_modes,): the IMM's model
    probabilities in the order of ``TrackerConfig.imm_accel_psd_m2_s3`` ((1.0,) for ``cv``)."""

    track_id: int
    stamp_s: float
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    pos_cov_m2: np.ndarray
    radius_m: float
    status: str
    state_cov: np.ndarray | None = None
    mode_probs: tuple[float, ...] = (1.0,)

    @property
    def confirmed(self) -> bool:
        return self.status == CONFIRMED


@dataclass
class Track:
    """Filter state and management counters of one obstacle track.

    hits_window: hit (True) / miss (False) per scan since creation, last ``window`` scans.
    """

    track_id: int
    filter: TrackFilter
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

    @property
    def kf(self) -> KalmanFilter | IMMEstimator:
        """The filterpy estimator (KalmanFilter or IMMEstimator; ``x`` (6, 1), ``P`` (6, 6))."""
        return self.filter.kf

    def estimate(self) -> TrackEstimate:
        return _estimate(self, self.filter.x, self.filter.P, self.stamp_s)


def _estimate(track: Track, x: np.ndarray, P: np.ndarray, stamp_s: float) -> TrackEstimate:
    return TrackEstimate(track_id=track.track_id, stamp_s=stamp_s, pos_m=x[0:3].copy(),
                         vel_m_s=x[3:6].copy(), pos_cov_m2=P[0:3, 0:3].copy(),
                         radius_m=track.radius_m, status=track.status, state_cov=P.copy(),
                         mode_probs=tuple(float(p) for p in track.filter.mode_probs))


def new_filter(pos_m: np.ndarray, pos_sigma_m: float, vel_m_s: np.ndarray | None,
               vel_sigma_m_s: float, config: TrackerConfig) -> TrackFilter:
    """The estimator of a track initiated from one detection: position from the measurement
    with its noise, velocity from the measured one if given, else zero, with
    ``vel_sigma_m_s``; the motion model from ``config.model``."""
    x0 = np.zeros(DIM_X)
    x0[0:3] = pos_m
    if vel_m_s is not None:
        x0[3:6] = vel_m_s
    P0 = np.diag([pos_sigma_m**2] * 3 + [vel_sigma_m_s**2] * 3)
    if config.model == "cv":
        return CVFilter(x0, P0, pos_sigma_m, config.accel_psd_m2_s3)
    return IMMFilter(x0, P0, pos_sigma_m, config.imm_accel_psd_m2_s3, config.imm_sojourn_s)


def predict(track: Track, t_s: float) -> None:
    """Move the track's state to time ``t_s`` (no-op when ``t_s <= track.stamp_s``)."""
    dt_s = t_s - track.stamp_s
    if dt_s <= 0.0:
        return
    track.filter.predict(dt_s)
    track.stamp_s = t_s


def predicted(track: Track, t_s: float) -> TrackEstimate:
    """The track's state extrapolated to ``t_s`` without changing the track (times before
    the track's own stamp give its current state)."""
    dt_s = t_s - track.stamp_s
    if dt_s <= 0.0:
        return track.estimate()
    x, P = track.filter.prediction(dt_s)
    return _estimate(track, x, P, t_s)


def gate_distances(track: Track, z_m: np.ndarray, sigmas_m: np.ndarray, per_model: bool = True,
                   gate_psd_m2_s3: float = np.inf) -> np.ndarray:
    """The d^2 (n,) that gate and associate position measurements z_m (n, 3) of 1-sigma
    ``sigmas_m`` (n,): with ``per_model`` the smallest over the filter's models of each
    model's own d^2 (a measurement is inside the union of the models' gates: a turn the
    quiet model finds impossible is still gated by the manoeuvre model), each model's last
    process noise counted at most at ``gate_psd_m2_s3``; else the combined estimate's."""
    priors = track.filter.model_priors(gate_psd_m2_s3) if per_model else [(track.filter.x, track.filter.P)]
    eye = np.eye(3)
    R = sigmas_m[:, None, None] ** 2 * eye  # (n, 3, 3)
    best = np.full(len(z_m), np.inf)
    for x, P in priors:
        y = z_m - x[0:3]
        S = P[0:3, 0:3] + R
        d2 = np.einsum("ni,ni->n", y, np.linalg.solve(S, y[:, :, None])[:, :, 0])
        np.minimum(best, d2, out=best)
    return best


def update(track: Track, z_m: np.ndarray, sigma_m: float, vel_m_s: np.ndarray | None = None,
           vel_sigma_m_s: float | None = None) -> None:
    """Update with a position measurement z_m (3,) of 1-sigma noise ``sigma_m`` per axis and,
    if both are given, a measured velocity (3,) of 1-sigma ``vel_sigma_m_s`` per axis."""
    z = np.asarray(z_m, dtype=float)
    if vel_m_s is None or vel_sigma_m_s is None:
        H, R = measurement_model(sigma_m)
    else:
        z = np.concatenate([z, np.asarray(vel_m_s, dtype=float)])
        H, R = measurement_model(sigma_m, vel_sigma_m_s)
    track.filter.update(z, H, R)
