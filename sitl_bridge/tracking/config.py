"""Tracker settings (local NED metres, seconds)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from sim.scenario import ObstacleSpec, Scenario
from sitl_bridge.tracking.association import ASSOCIATION_METHODS

MOTION_MODELS = ("imm", "cv")
GATING = ("models", "combined")
_CHOICES = {"association": ASSOCIATION_METHODS, "model": MOTION_MODELS, "gating": GATING}
_TUPLES = ("imm_accel_psd_m2_s3", "imm_sojourn_s")


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`~sitl_bridge.tracking.tracker.ObstacleTracker`.

    model: the motion model of each track. ``imm`` (default): an interacting multiple model
    filter over constant-velocity models, one per entry of ``imm_accel_psd_m2_s3`` (white-noise
    acceleration PSD q per axis, m^2/s^3: a quiet model and a manoeuvre model), switching as a
    Markov chain with expected sojourn times ``imm_sojourn_s`` (s, one per model). ``cv``: one
    constant-velocity Kalman filter with ``accel_psd_m2_s3``. The default model set, for
    obstacles of unknown kind: exact constant velocity (q = 0: a patrol leg, a bounce run),
    a random walk (q = 0.5: a 2 m/s obstacle turning ~0.3 rad per 0.5 s) and manoeuvres
    (q = 300: a 3 m/s reversal within one 0.5 s scan is ~1/3 sigma); sojourn times 60 s,
    20 s and 0.5 s. :func:`tracker_config_for` fits the set to a scenario's obstacles.
    accel_psd_m2_s3: q of the ``cv`` model (m^2/s^3).
    gating: ``models`` (default): a detection is gated and associated by the smallest of the
    IMM models' own d^2 (inside the union of their gates); ``combined``: by the d^2 of the
    combined estimate. The same for ``cv``. gate_accel_psd_m2_s3: for gating (not for the
    estimate), a model's process noise over the last prediction counts at most at this PSD:
    the manoeuvre model is tuned for instant turn-rounds, and its full noise would accept
    jumps of tens of metres per second (30 m^2/s^3: a velocity change of sigma 3.9 m/s over
    0.5 s).
    use_velocity: update with a detection's measured velocity when it states its noise
    (``vel_sigma_m_s``); else position only.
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

    model: str = "imm"
    accel_psd_m2_s3: float = 0.5
    imm_accel_psd_m2_s3: tuple[float, ...] = (0.0, 0.5, 300.0)
    imm_sojourn_s: tuple[float, ...] = (60.0, 20.0, 0.5)
    use_velocity: bool = True
    gating: str = "models"
    gate_accel_psd_m2_s3: float = 30.0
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
        for name in _TUPLES:  # lists (from TOML or JSON) are taken as tuples
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _CHOICES:
                if value not in _CHOICES[f.name]:
                    raise ValueError(f"TrackerConfig.{f.name} must be one of {list(_CHOICES[f.name])}, "
                                     f"got {value!r}")
            elif f.name == "use_velocity":
                if not isinstance(value, bool):
                    raise ValueError(f"TrackerConfig.use_velocity must be a bool, got {value!r}")
            elif f.name in _TUPLES:
                self._check_tuple(f.name, value, allow_zero=f.name == "imm_accel_psd_m2_s3")
            elif not _finite_number(value):
                raise ValueError(f"TrackerConfig.{f.name} must be a finite number, got {value!r}")
        if len(self.imm_accel_psd_m2_s3) != len(self.imm_sojourn_s):
            raise ValueError("TrackerConfig.imm_sojourn_s needs one sojourn time per entry of imm_accel_psd_m2_s3, "
                             f"got {len(self.imm_sojourn_s)} for {len(self.imm_accel_psd_m2_s3)}")
        if not 0.0 < self.gate_prob < 1.0:
            raise ValueError(f"TrackerConfig.gate_prob must lie in (0, 1), got {self.gate_prob}")
        if not 1 <= self.confirm_hits <= self.confirm_window:
            raise ValueError("TrackerConfig needs 1 <= confirm_hits <= confirm_window, got "
                             f"{self.confirm_hits} of {self.confirm_window}")
        for name in ("delete_misses", "max_tracks"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrackerConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("accel_psd_m2_s3", "max_pos_sigma_m", "init_vel_sigma_m_s", "gate_accel_psd_m2_s3"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TrackerConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.default_radius_m < 0:
            raise ValueError(f"TrackerConfig.default_radius_m must be >= 0, got {self.default_radius_m}")


    def _check_tuple(self, name: str, value: Any, allow_zero: bool) -> None:
        bound = ">= 0" if allow_zero else "> 0"
        if (not isinstance(value, tuple) or len(value) < 2
                or not all(_finite_number(v) and (v >= 0 if allow_zero else v > 0) for v in value)):
            raise ValueError(f"TrackerConfig.{name} must be a tuple of at least 2 finite numbers {bound}, "
                             f"got {value!r}")


def _finite_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


#: PSD (m^2/s^3) and expected sojourn (s) of the IMM's exact constant-velocity and manoeuvre
#: models in :func:`tracker_config_for`; the random-walk model's sojourn.
QUIET_MODEL = (0.0, 60.0)
MANOEUVRE_MODEL = (300.0, 0.5)
RANDOM_WALK_SOJOURN_S = 20.0


def random_walk_psd_m2_s3(speed_m_s: float, turn_sigma_rad: float, step_s: float) -> float:
    """White-noise acceleration PSD per axis (m^2/s^3) that matches a random walk of
    :mod:`sim.motion`: each step the velocity gets N(0, (turn_sigma * speed)^2) per axis and
    is scaled back to ``speed``, so about 2 of the 3 axes of that noise remain; spread over
    the 3 axes and the step, q = (2/3) (turn_sigma * speed)^2 / step_s."""
    return (2.0 / 3.0) * (turn_sigma_rad * speed_m_s) ** 2 / step_s


def _random_walk_psds(scenario: Scenario) -> list[float]:
    mpu, step_s = scenario.space.meters_per_unit, scenario.space.step_s
    walks = [(o.speed, o.turn_sigma_rad) for o in scenario.obstacles if o.motion == "random_walk"]
    layout = scenario.random_layout
    if layout is not None and layout.n_moving_obstacles > 0 and layout.moving_obstacle_motion == "random_walk":
        walks.append((layout.moving_obstacle_speed, ObstacleSpec.turn_sigma_rad))
    return [random_walk_psd_m2_s3(speed * mpu / step_s, sigma, step_s) for speed, sigma in walks]


def tracker_config_for(scenario: Scenario, **overrides: Any) -> TrackerConfig:
    """Tracker settings scaled to a scenario: prior speed from the UAV speed (obstacles are
    slower), default radius from the largest obstacle, in metres and seconds; the IMM's
    model set from the obstacles' motions: exact constant velocity and manoeuvres
    (:data:`QUIET_MODEL`, :data:`MANOEUVRE_MODEL`: patrols, bounces and static obstacles
    move at piecewise-constant velocity), plus, between them, a random-walk model with the
    largest PSD of the scenario's random walks (:func:`random_walk_psd_m2_s3`)."""
    mpu = scenario.space.meters_per_unit
    radii = [o.radius for o in scenario.obstacles] or (
        [scenario.random_layout.obstacle_radius_range[1]] if scenario.random_layout else [1.0])
    walk_psds = _random_walk_psds(scenario)
    psds, sojourns = [QUIET_MODEL[0]], [QUIET_MODEL[1]]
    if walk_psds:
        psds.append(max(walk_psds))
        sojourns.append(RANDOM_WALK_SOJOURN_S)
    psds.append(MANOEUVRE_MODEL[0])
    sojourns.append(MANOEUVRE_MODEL[1])
    settings: dict[str, Any] = {"init_vel_sigma_m_s": max(scenario.speed_m_s, 0.5),
                                "default_radius_m": max(radii) * mpu,
                                "imm_accel_psd_m2_s3": tuple(psds), "imm_sojourn_s": tuple(sojourns)}
    settings.update(overrides)
    return TrackerConfig(**settings)
