"""The simulated radar and world truth, published over zenoh as ``swarmsearch.radar/1`` and
``swarmsearch.world/1`` (:mod:`sitl_bridge.bus.messages`), the schema a real radar driver
publishes too.

Obstacle returns come from :func:`sim.sensing.sense_obstacles` (the scenario's noise and
detection probability, as in training). Targets: one within ``uav.radar_range`` of the
vehicle is detected with ``sensing.target_detection_prob``, its position with the same
Gaussian position noise, and names the target (``sensor_id`` ``"target-<index>"``: the
simulator knows which target it saw), so the team counts a moving target found at two places
once (:class:`sitl_bridge.agent.team.TeamKnowledge` merges reports by id). Sigmas are
reported in metres (m/s), at least 1 cm (1 cm/s), the schema's lower bound. Crashed and failed
vehicles see nothing (their scans are empty).
"""

from __future__ import annotations

import logging
from typing import Protocol

import numpy as np

from sim.geo import ned_m_to_world, world_to_ned_m
from sim.sensing import sense_obstacles
from sitl_bridge.bus.messages import (
    ObstacleTruth,
    RadarDetection,
    RadarMessage,
    TargetTruth,
    VehicleTruth,
    WorldMessage,
)
from sitl_bridge.sitl.fleet import Fleet
from sitl_bridge.sitl.world_truth import ScenarioWorld

log = logging.getLogger(__name__)
MIN_SIGMA = 0.01


class Feed(Protocol):
    """Where radar scans and world truth go (:class:`sitl_bridge.bus.session.SwarmFeed`)."""

    def publish_radar(self, msg: RadarMessage) -> int: ...

    def publish_world(self, msg: WorldMessage) -> int: ...


def _vec(row: np.ndarray) -> tuple[float, float, float]:
    return (float(row[0]), float(row[1]), float(row[2]))


def target_sensor_id(index: int) -> str:
    """The ``sensor_id`` of target ``index``'s radar returns."""
    return f"target-{int(index)}"


def scan(world: ScenarioWorld, pos_ned_m: np.ndarray, active: np.ndarray, stamp_s: float,
         rng: np.random.Generator) -> list[RadarMessage]:
    """One radar scan per vehicle: vehicles (N, 3) NED m, active (N,) bool."""
    sc, mpu, step_s = world.scenario, world.mpu, world.step_s
    uav_world = ned_m_to_world(pos_ned_m, mpu)
    det = sense_obstacles(sc, world.sensing_state(uav_world, active), rng)
    pos_sigma = max(sc.sensing.position_noise_sigma * mpu, MIN_SIGMA)
    vel_sigma = max(sc.sensing.velocity_noise_sigma * mpu / step_s, MIN_SIGMA)
    obstacle_ned = world_to_ned_m(det.position[0], mpu)
    obstacle_vel = world_to_ned_m(det.velocity[0], mpu) / step_s
    radius_m = det.radius[0] * mpu
    targets = world.target_pos_world()
    in_range = np.linalg.norm(uav_world[:, None, :] - targets[None, :, :], axis=2) <= sc.uav.radar_range
    in_range &= active[:, None]
    if sc.sensing.target_detection_prob < 1.0:
        in_range &= rng.random(in_range.shape) < sc.sensing.target_detection_prob
    noise = rng.standard_normal((*in_range.shape, 3)) * sc.sensing.position_noise_sigma
    target_ned = world_to_ned_m(targets[None, :, :] + noise, mpu)
    world.target_found |= in_range.any(axis=0)
    out = []
    for i in range(pos_ned_m.shape[0]):
        found = [RadarDetection("obstacle", _vec(obstacle_ned[i, k]), pos_sigma, _vec(obstacle_vel[i, k]),
                                vel_sigma, float(radius_m[i, k]))
                 for k in np.flatnonzero(det.valid[0, i]).tolist()]
        found += [RadarDetection("target", _vec(target_ned[i, t]), pos_sigma, sensor_id=target_sensor_id(t))
                  for t in np.flatnonzero(in_range[i]).tolist()]
        out.append(RadarMessage(stamp_s=stamp_s, uav=i, detections=tuple(found)))
    return out


def world_message(world: ScenarioWorld, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray,
                  stamp_s: float) -> WorldMessage:
    """Ground truth now: every vehicle, obstacle and target in NED metres."""
    centres, radii = world.obstacles_ned_m()
    obstacle_vel = world.obstacle_vel_ned_m_s()
    vehicles = tuple(VehicleTruth(i, _vec(p), _vec(v)) for i, (p, v) in enumerate(zip(pos_ned_m, vel_ned_m_s,
                                                                                      strict=True)))
    obstacles = tuple(ObstacleTruth(_vec(c), _vec(v), float(r)) for c, v, r in zip(centres, obstacle_vel, radii,
                                                                                   strict=True))
    targets = tuple(TargetTruth(_vec(t), bool(f)) for t, f in zip(world.targets_ned_m(), world.target_found,
                                                                 strict=True))
    return WorldMessage(stamp_s=stamp_s, vehicles=vehicles, obstacles=obstacles, targets=targets)


class WorldPublisher:
    """Publishes radar scans at ``radar_hz`` and world truth at ``world_hz`` (simulated time)."""

    def __init__(self, feed: Feed, world: ScenarioWorld, rng: np.random.Generator,
                 radar_hz: float, world_hz: float) -> None:
        if radar_hz < 0 or world_hz < 0:
            raise ValueError(f"radar_hz and world_hz must be >= 0, got {radar_hz}, {world_hz}")
        self.feed, self.world, self.rng = feed, world, rng
        self.radar_interval_s = 1.0 / radar_hz if radar_hz > 0 else None
        self.world_interval_s = 1.0 / world_hz if world_hz > 0 else None
        self._next_radar_s = self._next_world_s = 0.0
        self.radar_published = self.world_published = self.errors = 0

    def on_tick(self, sim_time_s: float, stamp_s: float, fleet: Fleet) -> None:
        """Publish what is due at ``sim_time_s``; publishing errors are logged and counted."""
        pos_ned_m, vel_ned_m_s = fleet.batch.pos_ned_m, fleet.batch.vel_ned_m_s
        try:
            if self.radar_interval_s is not None and sim_time_s >= self._next_radar_s - 1e-9:
                self._next_radar_s = max(self._next_radar_s + self.radar_interval_s, sim_time_s)
                active = np.array([not ap.out_of_action for ap in fleet.autopilots])
                for msg in scan(self.world, pos_ned_m, active, stamp_s, self.rng):
                    self.feed.publish_radar(msg)
                    self.radar_published += 1
            if self.world_interval_s is not None and sim_time_s >= self._next_world_s - 1e-9:
                self._next_world_s = max(self._next_world_s + self.world_interval_s, sim_time_s)
                self.feed.publish_world(world_message(self.world, pos_ned_m, vel_ned_m_s, stamp_s))
                self.world_published += 1
        except Exception:
            self.errors += 1
            log.warning("publishing radar/world failed (%d so far)", self.errors, exc_info=self.errors == 1)
