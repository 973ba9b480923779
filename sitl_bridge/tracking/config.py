"""Tracker settings (local NED metres, seconds)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from sim.scenario import Scenario
from sitl_bridge.tracking.association import ASSOCIATION_METHODS


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`~sitl_bridge.tracking.tracker.ObstacleTracker`.

    accel_psd_m2_s3: white-noise acceleration power spectral density q per axis (m^2/s^3).
    gate_prob: chi-square gate probability (3 dof). association: gnn | nearest.
    confirm_hits / confirm_window: a tentative track is confirmed after M hits in its last
    N scans (M of N). A tentative track that has seen N scans without confirmation is deleted.
    delete_misses: a confirmed track is deleted after K consecutive misses.
    max_pos_sigma_m: a track whose largest position standard deviation exceeds this is
    deleted (it has coasted too long to be useful).
    init_vel_sigma_m_s: prior velocity standard deviation of a new track when the detection
    has no velocity. default_radius_m: radius of a track until a detection reports one.
    max_tracks: at most this many tracks live at once (further initiations are refused).
    """

    accel_psd_m2_s3: float = 0.5
    gate_prob: float = 0.99
    association: str = "gnn"
    confirm_hits: int = 3
    confirm_window: int = 4
    delete_misses: int = 4
    max_pos_sigma_m: float = 10.0
    init_vel_sigma_m_s: float = 3.0
    default_radius_m: float = 1.0
    max_tracks: int = 256

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "association":
                if value not in ASSOCIATION_METHODS:
                    raise ValueError(f"TrackerConfig.association must be one of {list(ASSOCIATION_METHODS)}, "
                                     f"got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"TrackerConfig.{f.name} must be a finite number, got {value!r}")
        if not 0.0 < self.gate_prob < 1.0:
            raise ValueError(f"TrackerConfig.gate_prob must lie in (0, 1), got {self.gate_prob}")
        if not 1 <= self.confirm_hits <= self.confirm_window:
            raise ValueError("TrackerConfig needs 1 <= confirm_hits <= confirm_window, got "
                             f"{self.confirm_hits} of {self.confirm_window}")
        for name in ("delete_misses", "max_tracks"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrackerConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("accel_psd_m2_s3", "max_pos_sigma_m", "init_vel_sigma_m_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TrackerConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.default_radius_m < 0:
            raise ValueError(f"TrackerConfig.default_radius_m must be >= 0, got {self.default_radius_m}")


def tracker_config_for(scenario: Scenario, **overrides: Any) -> TrackerConfig:
    """Tracker settings scaled to a scenario: prior speed from the UAV speed (obstacles are
    slower), default radius from the largest obstacle, in metres and seconds."""
    mpu = scenario.space.meters_per_unit
    radii = [o.radius for o in scenario.obstacles] or (
        [scenario.random_layout.obstacle_radius_range[1]] if scenario.random_layout else [1.0])
    settings: dict[str, Any] = {"init_vel_sigma_m_s": max(scenario.speed_m_s, 0.5),
                                "default_radius_m": max(radii) * mpu}
    settings.update(overrides)
    return TrackerConfig(**settings)
