"""N simulated vehicles of a scenario: autopilots, batched dynamics, geofence and collisions.

No sockets and no clock: :meth:`Fleet.step` advances everything by ``dt_s`` simulated
seconds. Frames: local NED metres around the world origin (the scenario's home); vehicle i
starts on the ground below the scenario's start i (extra vehicles on a lattice). What each
vehicle reports as its own local frame has its origin at its start (``origin="per-vehicle"``,
as PX4) or at the world origin (``"scenario"``).

Per step: each autopilot reads its kinematics and says what to fly; the batched controller
turns position targets into velocity setpoints; the dynamics advance; positions are
clamped into the scenario box (a breach triggers GF_ACTION); the world (obstacles,
targets) advances; a vehicle inside an obstacle or on its surface, or within
``uav.separation`` of another airborne vehicle, crashes: the world's own collision rule
(:func:`sim.world.step_world`, step 4: surface distance <= 0, distance <= separation; see
:func:`obstacle_contacts` and :func:`separation_contacts`).

Planned failures (``FleetConfig.failures``, :mod:`.failures`): at the start of the first step
at or after a failure's time the vehicle fails (:meth:`Autopilot.fail`: motors off for good).
As in the env (:func:`sim.attrition.fail_due_uavs`) a failed vehicle is no collision and no
searcher: it is left out of the collision checks (falling, or on the ground), the world is told
it does not fly, and the radar sees nothing for it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.geo import GeoOrigin, world_to_ned_m
from sim.scenario import Scenario
from sim.vehicle import MulticopterBatch, MulticopterLimits, velocity_to_reach
from sitl_bridge.autopilot.autopilot import Autopilot, AutopilotConfig
from sitl_bridge.autopilot.kinematics import Kinematics
from sitl_bridge.sitl.failures import FailureRecord, PlannedFailure
from sitl_bridge.sitl.personalities import personality_named

log = logging.getLogger(__name__)


class WorldTruth(Protocol):
    """The moving world the vehicles fly in, in local NED metres, advanced in seconds."""

    def advance(self, dt_s: float) -> None: ...

    def observe_vehicles(self, pos_ned_m: np.ndarray, flying: np.ndarray) -> None:
        """Where the vehicles are now ((N, 3) NED m, scenario frame) and which fly ((N,) bool)."""
        ...

    def obstacles_ned_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(centres (M, 3) m NED, radii (M,) m) now."""
        ...


def start_positions_world(scenario: Scenario, n: int) -> np.ndarray:
    """(n, 3) ground positions in world units: the scenario's starts at z = 0, then a
    lattice (spacing 1 unit, at least 4 separations) over the floor, skipping taken spots."""
    starts = [(x, y, 0.0) for x, y, _ in scenario.uav.starts[:n]]
    spacing = max(1.0, 4.0 * scenario.uav.separation)
    sx, sy, _ = scenario.space.size
    y = spacing / 2
    while len(starts) < n and y < sy:
        x = spacing / 2
        while len(starts) < n and x < sx:
            if all(math.hypot(x - px, y - py) >= spacing for px, py, _ in starts):
                starts.append((x, y, 0.0))
            x += spacing
        y += spacing
    if len(starts) < n:
        raise ValueError(f"--vehicles {n}: only {len(starts)} start spots fit in the space of "
                         f"scenario '{scenario.name}'")
    return np.array(starts, dtype=np.float64)


def obstacle_contacts(pos_ned_m: np.ndarray, centres_ned_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """(N, M) bool: vehicle n (positions (N, 3) m) is inside obstacle m (centres (M, 3) m,
    radii (M,) m) or on its surface: distance <= radius, as the world's surface distance <= 0."""
    d = np.linalg.norm(pos_ned_m[:, None, :] - centres_ned_m[None, :, :], axis=2)
    return d <= radii_m[None, :]


def separation_contacts(pos_ned_m: np.ndarray, separation_m: float) -> np.ndarray:
    """(K, K) bool: vehicles a and b (positions (K, 3) m) are within ``separation_m`` of each
    other (distance <= separation, as the world's); never a vehicle with itself."""
    d = np.linalg.norm(pos_ned_m[:, None, :] - pos_ned_m[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return d <= separation_m


#: Where each vehicle's local NED frame has its origin: its own start (as a real PX4, whose
#: estimator starts where the vehicle is) or the scenario's world origin for all.
ORIGINS = ("per-vehicle", "scenario")


@dataclass(frozen=True)
class FleetConfig:
    """n_vehicles of ``scenario``; ready_after_s: simulated boot time before arming is
    allowed; battery_drain_pct_per_min: charge used per minute with motors on (0: none);
    origin: one of :data:`ORIGINS`; failures: the planned vehicle failures
    (:func:`sitl_bridge.sitl.failures.planned_failures`)."""

    scenario: Scenario
    n_vehicles: int
    ready_after_s: float = 1.0
    battery_drain_pct_per_min: float = 0.0
    autopilot: str = "px4"  # the personality (sitl_bridge.sitl.personalities): "px4" or "ardupilot"
    origin: str = "per-vehicle"
    failures: tuple[PlannedFailure, ...] = ()

    def __post_init__(self) -> None:
        if self.origin not in ORIGINS:
            raise ValueError(f"origin must be one of {ORIGINS}, got {self.origin!r}")
        bad = [f for f in self.failures if f.uav >= self.n_vehicles]
        if bad:
            raise ValueError(f"planned failures of vehicles the fleet does not have ({self.n_vehicles}): {bad}")


class Fleet:
    """The vehicles of one server process."""

    def __init__(self, config: FleetConfig, world: WorldTruth | None = None) -> None:
        if config.n_vehicles < 1 or config.n_vehicles > 250:
            raise ValueError(f"n_vehicles must be in [1, 250] (MAVLink system ids), got {config.n_vehicles}")
        sc = config.scenario
        self.config, self.world = config, world
        self.mpu = sc.space.meters_per_unit
        self.origin = GeoOrigin(sc.home.lat_deg, sc.home.lon_deg, sc.home.alt_m)
        self.starts_ned_m = world_to_ned_m(start_positions_world(sc, config.n_vehicles), self.mpu)
        size_x, size_y, size_z = sc.space.size
        self.fence_min = np.array([0.0, 0.0, -size_z * self.mpu])
        self.fence_max = np.array([size_y * self.mpu, size_x * self.mpu, 0.0])
        self._clip_max = np.array([size_y * self.mpu, size_x * self.mpu, np.inf])
        self.separation_m = sc.uav.separation * self.mpu
        self.batch = MulticopterBatch(self.starts_ned_m)
        self.autopilots = [self._make_autopilot(i) for i in range(config.n_vehicles)]
        self.battery_pct = np.full(config.n_vehicles, 100.0)
        self.crashes = 0
        self.failed = np.zeros(config.n_vehicles, dtype=bool)
        self.failure_records: list[FailureRecord] = []
        self._pending_failures = sorted(config.failures, key=lambda f: f.time_s)

    def _make_autopilot(self, i: int, boot_s: float = 0.0) -> Autopilot:
        home = tuple(self.starts_ned_m[i].tolist())
        ready_s = boot_s + self.config.ready_after_s
        personality = personality_named(self.config.autopilot)
        local_origin = (home[0], home[1], 0.0) if self.config.origin == "per-vehicle" else (0.0, 0.0, 0.0)
        cfg = AutopilotConfig(sysid=i + 1, home_ned_m=home, ready_after_s=ready_s,
                              fence_min_ned_m=tuple(self.fence_min.tolist()),
                              fence_max_ned_m=tuple(self.fence_max.tolist()),
                              dialect=personality.dialect, local_origin_ned_m=local_origin)
        return personality.autopilot(cfg, personality.param_table(personality.specs(i + 1, float(-self.fence_min[2]))))

    @property
    def n(self) -> int:
        return len(self.autopilots)

    def local_origins_ned_m(self) -> np.ndarray:
        """(n, 3) world NED metres of each vehicle's local frame origin."""
        return np.array([ap.local_origin_ned_m for ap in self.autopilots], dtype=np.float64)

    def step(self, now_s: float, dt_s: float) -> None:
        """Advance every vehicle from ``now_s`` by ``dt_s`` simulated seconds."""
        self._fail_due(now_s)
        b = self.batch
        pos, vel = b.pos_ned_m.tolist(), b.vel_ned_m_s.tolist()
        yaw, ground = b.yaw_rad.tolist(), b.on_ground.tolist()
        guidance = [ap.update(Kinematics(tuple(p), tuple(v), y, g), now_s)  # type: ignore[arg-type]
                    for ap, p, v, y, g in zip(self.autopilots, pos, vel, yaw, ground, strict=True)]
        rows = np.array([(*g.target_ned_m, *g.vel_ned_m_s, g.yaw_rad, g.yaw_rate_rad_s, g.cap_xy_m_s,
                          g.cap_up_m_s, g.cap_down_m_s, g.motors_on, ap.params["MPC_ACC_HOR"])
                         for g, ap in zip(guidance, self.autopilots, strict=True)], dtype=np.float64)
        limits = MulticopterLimits(speed_xy_m_s=rows[:, 8], speed_up_m_s=rows[:, 9],
                                   speed_down_m_s=rows[:, 10], accel_xy_m_s2=rows[:, 12])
        target, wanted = rows[:, 0:3], np.nan_to_num(rows[:, 3:6])
        by_position = np.isfinite(target)
        if by_position.any():
            reach = velocity_to_reach(b.pos_ned_m, np.where(by_position, target, b.pos_ned_m), limits)
            wanted = np.where(by_position, reach, wanted)
        b.step(wanted, rows[:, 6], rows[:, 7], rows[:, 11] > 0.5, limits=limits, dt_s=dt_s)
        later = now_s + dt_s
        self._apply_fence(later)
        if self.world is not None:
            self.world.observe_vehicles(b.pos_ned_m, ~b.on_ground & ~self.failed)
            self.world.advance(dt_s)
            self._obstacle_collisions(later)
        self._vehicle_collisions(later)
        self._reboots(later)
        if self.config.battery_drain_pct_per_min > 0:
            on = rows[:, 11] > 0.5
            self.battery_pct[on] = np.maximum(0.0, self.battery_pct[on]
                                              - self.config.battery_drain_pct_per_min * dt_s / 60.0)

    def _apply_fence(self, now_s: float) -> None:
        b = self.batch
        low, high = b.pos_ned_m < self.fence_min, b.pos_ned_m > self.fence_max
        high[:, 2] = False  # the ground is not a fence
        out = low | high
        if not out.any():
            return
        np.clip(b.pos_ned_m, self.fence_min, self._clip_max, out=b.pos_ned_m)
        b.vel_ned_m_s[(low & (b.vel_ned_m_s < 0)) | (high & (b.vel_ned_m_s > 0))] = 0.0
        for i in np.flatnonzero(out.any(axis=1)).tolist():
            axis = "altitude" if out[i, 2] else "horizontal bounds"
            self.autopilots[i].fence_breach(now_s, f"scenario {axis}")

    def _obstacle_collisions(self, now_s: float) -> None:
        centres, radii = self.world.obstacles_ned_m()  # type: ignore[union-attr]
        if len(radii) == 0:
            return
        in_play = ~self.batch.on_ground & ~self.failed
        hit = obstacle_contacts(self.batch.pos_ned_m, centres, radii) & in_play[:, None]
        for i in np.flatnonzero(hit.any(axis=1)).tolist():
            k = int(np.argmax(hit[i]))
            self.crash(i, f"collided with obstacle {k}", now_s)

    def _vehicle_collisions(self, now_s: float) -> None:
        if self.n < 2 or self.separation_m <= 0:
            return
        b = self.batch
        flying = ~b.on_ground & ~self.failed
        if flying.sum() < 2:
            return
        idx = np.flatnonzero(flying)
        close = separation_contacts(b.pos_ned_m[idx], self.separation_m)
        for a in np.flatnonzero(close.any(axis=1)).tolist():
            other = int(idx[int(np.argmax(close[a]))])
            self.crash(int(idx[a]), f"collided with vehicle {other + 1}", now_s)

    def _fail_due(self, now_s: float) -> None:
        """Fail the vehicles whose planned time has come (see the module docstring)."""
        while self._pending_failures and self._pending_failures[0].time_s <= now_s + 1e-6:
            planned = self._pending_failures.pop(0)
            i = planned.uav
            if not self.autopilots[i].fail(now_s):
                continue
            self.failed[i] = True
            north_m, east_m, down_m = (float(v) for v in self.batch.pos_ned_m[i])
            self.failure_records.append(FailureRecord(i, planned.step, now_s, (north_m, east_m, down_m)))
            log.warning("vehicle %d failed as planned (scenario step %d) at t=%.2f s, %.1f m up: motors stopped",
                        i + 1, planned.step, now_s, max(-down_m, 0.0))

    def crash(self, i: int, reason: str, now_s: float) -> None:
        """Vehicle i crashed: motors off, dropped onto the ground where it was."""
        log.warning("vehicle %d crashed: %s", i + 1, reason)
        self.crashes += 1
        self.autopilots[i].crash(reason, now_s)
        self.batch.pos_ned_m[i, 2] = 0.0
        self.batch.vel_ned_m_s[i] = 0.0
        self.batch.accel_ned_m_s2[i] = 0.0
        self.batch.on_ground[i] = True

    def _reboots(self, now_s: float) -> None:
        for i, ap in enumerate(self.autopilots):
            if ap.state.reboot_requested:
                fresh = self._make_autopilot(i, boot_s=now_s)
                fresh.params = ap.params  # parameters survive a reboot
                ap.state, ap.config = fresh.state, fresh.config
                ap.local_origin_ned_m = fresh.local_origin_ned_m  # the estimator starts again here
                ap.boots += 1
                self.batch.pos_ned_m[i] = self.starts_ned_m[i]
                self.batch.vel_ned_m_s[i] = 0.0
                self.batch.yaw_rad[i] = 0.0
                self.battery_pct[i] = 100.0
                ap.statustext(6, "Rebooted")
