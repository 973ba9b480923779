"""Multi-target obstacle tracker: predict, gate and associate, update, initiate, delete.

One scan at a time (:meth:`ObstacleTracker.update` or :meth:`~ObstacleTracker.ingest` for a
whole radar message): every live track is predicted to the scan's timestamp (F and Q rebuilt
from each track's own delta), detections are gated (Mahalanobis, chi-square 3 dof) and
associated (GNN), associated tracks are updated (filterpy's IMMEstimator over quiet and
manoeuvre constant-velocity models, or one KalmanFilter: ``TrackerConfig.model``), unassociated
detections start tentative tracks, tentative tracks are confirmed after M hits in N scans and
tracks are deleted after K consecutive misses, N unconfirmed scans or too much uncertainty.

Gating uses the combined (IMM) predicted position and 3 dof whatever the detection carries;
the update then uses the detection's measured velocity too when it states its noise and
``TrackerConfig.use_velocity`` is set (a velocity innovation at a turn-round is what tells the
manoeuvre model to take over, so it must not gate the detection out).

A track counts a *miss* only in a scan that should have seen it: when the caller gives the
sensor position and range, a track whose predicted surface lies beyond the range is neither
hit nor missed (it coasts, its covariance growing, until seen again or too uncertain).

All in local NED metres and seconds; timestamps come from the data (no clock is read).
Scans older than the newest one seen are dropped and counted (``out_of_order``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl_bridge.bus.messages import RadarDetection, RadarMessage
from sitl_bridge.tracking import management
from sitl_bridge.tracking.association import associate, gate_threshold
from sitl_bridge.tracking.config import TrackerConfig
from sitl_bridge.tracking.protocol import ScanReport
from sitl_bridge.tracking.track import CONFIRMED, Track, TrackEstimate, gate_distances, predict, predicted, update


class ObstacleTracker:
    """Tracks obstacles from radar scans; the default
    :class:`~sitl_bridge.tracking.protocol.Tracker` of the agent (names ``imm`` and ``cv`` in
    :mod:`sitl_bridge.tracking.registry`). Not thread-safe: call from one thread (the
    agent's decision loop)."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._gate = gate_threshold(self.config.gate_prob, 3)
        self._tracks: list[Track] = []
        self._next_id = 1
        self._last_scan_s: float | None = None
        self.counters = {"scans": 0, "out_of_order": 0, "refused_initiations": 0,
                         "initiated": 0, "confirmed": 0, "deleted": 0}

    @property
    def last_scan_s(self) -> float | None:
        return self._last_scan_s

    def ingest(self, msg: RadarMessage, sensor_pos_m: Sequence[float] | np.ndarray | None = None,
               sensor_range_m: float | None = None) -> ScanReport | None:
        """One radar message: its obstacle detections at its ``stamp_s`` (targets ignored)."""
        dets = [d for d in msg.detections if d.kind == "obstacle"]
        return self.update(msg.stamp_s, dets, sensor_pos_m, sensor_range_m)

    def update(self, stamp_s: float, detections: Sequence[RadarDetection],
               sensor_pos_m: Sequence[float] | np.ndarray | None = None,
               sensor_range_m: float | None = None) -> ScanReport | None:
        """Process one scan taken at ``stamp_s``; None if it is older than the last scan."""
        if self._last_scan_s is not None and stamp_s < self._last_scan_s:
            self.counters["out_of_order"] += 1
            return None
        self._last_scan_s = stamp_s
        self.counters["scans"] += 1
        for track in self._tracks:
            predict(track, stamp_s)
        z = np.array([d.pos_ned_m for d in detections], dtype=float).reshape(-1, 3)
        d2 = self._distances(z, detections)
        assoc = associate(d2, self._gate, self.config.association)
        for ti, di in assoc.pairs:
            track, det = self._tracks[ti], detections[di]
            if self.config.use_velocity and det.vel_ned_m_s is not None and det.vel_sigma_m_s is not None:
                update(track, z[di], det.pos_sigma_m, np.asarray(det.vel_ned_m_s, dtype=float), det.vel_sigma_m_s)
            else:
                update(track, z[di], det.pos_sigma_m)
            track.observe_radius(det.radius_m)
            track.record(hit=True)
        for ti in assoc.unassigned_tracks:
            if self._in_view(self._tracks[ti], sensor_pos_m, sensor_range_m):
                self._tracks[ti].record(hit=False)
        initiated, refused = self._initiate(stamp_s, [detections[i] for i in assoc.unassigned_detections])
        confirmed, deleted = self._manage()
        return ScanReport(stamp_s=stamp_s, detections=len(detections), associated=len(assoc.pairs),
                          initiated=initiated, refused_initiations=refused,
                          confirmed_ids=confirmed, deleted=deleted)

    def _distances(self, z: np.ndarray, detections: Sequence[RadarDetection]) -> np.ndarray:
        d2 = np.full((len(self._tracks), len(detections)), np.inf)
        if not detections:
            return d2
        per_model = self.config.gating == "models"
        sigmas = np.array([d.pos_sigma_m for d in detections], dtype=float)
        for ti, track in enumerate(self._tracks):
            d2[ti] = gate_distances(track, z, sigmas, per_model, self.config.gate_accel_psd_m2_s3)
        return d2

    @staticmethod
    def _in_view(track: Track, sensor_pos_m: Sequence[float] | np.ndarray | None, sensor_range_m: float | None) -> bool:
        if sensor_pos_m is None or sensor_range_m is None:
            return True
        centre_m = float(np.linalg.norm(track.filter.x[0:3] - np.asarray(sensor_pos_m, dtype=float)))
        return centre_m - track.radius_m <= sensor_range_m

    def _initiate(self, stamp_s: float, detections: Sequence[RadarDetection]) -> tuple[int, int]:
        initiated = refused = 0
        for det in detections:
            if len(self._tracks) >= self.config.max_tracks:
                refused += 1
                continue
            self._tracks.append(management.initiate(self._next_id, det, stamp_s, self.config))
            self._next_id += 1
            initiated += 1
        self.counters["initiated"] += initiated
        self.counters["refused_initiations"] += refused
        return initiated, refused

    def _manage(self) -> tuple[tuple[int, ...], tuple[tuple[int, str], ...]]:
        confirmed = tuple(t.track_id for t in self._tracks if management.confirm(t, self.config))
        keep, deleted = [], []
        for track in self._tracks:
            why = management.should_delete(track, self.config)
            if why is None:
                keep.append(track)
            else:
                management.delete(track)
                deleted.append((track.track_id, why))
        self._tracks = keep
        self.counters["confirmed"] += len(confirmed)
        self.counters["deleted"] += len(deleted)
        return confirmed, tuple(deleted)

    def tracks(self, confirmed_only: bool = True) -> list[TrackEstimate]:
        """Live tracks at their own last stamp (the last scan's time)."""
        return [t.estimate() for t in self._tracks if t.status == CONFIRMED or not confirmed_only]

    def predict_to(self, t_s: float, confirmed_only: bool = True) -> list[TrackEstimate]:
        """Live tracks extrapolated to time ``t_s`` (e.g. the time a setpoint takes effect),
        without changing them; a ``t_s`` before a track's stamp gives its current state."""
        return [predicted(t, t_s) for t in self._tracks
                if t.status == CONFIRMED or not confirmed_only]

    def __len__(self) -> int:
        return len(self._tracks)
