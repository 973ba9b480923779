"""The agent's obstacle path runs on any :class:`~sitl_bridge.tracking.Tracker`: a tracker
written here (every obstacle detection of the last scan is a confirmed track at rest) feeds
the runner's obstacles, and the decision reverses a move toward one of them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.eventlog import EventLog
from sitl_bridge.agent.obstacles import TrackedObstacles
from sitl_bridge.agent.runner import AgentRunner
from sitl_bridge.agent.swarm_clock import SwarmClock
from sitl_bridge.bus.messages import RadarDetection, RadarMessage
from sitl_bridge.tracking import (
    CONFIRMED,
    TRACKERS,
    ObstacleTracker,
    ScanReport,
    Tracker,
    TrackerConfig,
    TrackEstimate,
    make_tracker,
)

PAPER = load_scenario("paper")
MPU = PAPER.space.meters_per_unit
NORTH = 0  # paper5 action 0 is +Y (north)


class LastScanTracker:
    """Each obstacle detection of the latest scan is a confirmed track, at rest, radius as seen."""

    def __init__(self) -> None:
        self.scans: list[tuple[float, tuple[float, ...] | None, float | None]] = []
        self._tracks: list[TrackEstimate] = []

    def ingest(self, msg: RadarMessage, sensor_pos_m: Sequence[float] | None = None,
               sensor_range_m: float | None = None) -> ScanReport | None:
        self.scans.append((msg.stamp_s, None if sensor_pos_m is None else tuple(sensor_pos_m), sensor_range_m))
        obstacles = [d for d in msg.detections if d.kind == "obstacle"]
        self._tracks = [TrackEstimate(k + 1, msg.stamp_s, np.asarray(d.pos_ned_m, float), np.zeros(3),
                                      np.eye(3), d.radius_m, CONFIRMED)  # type: ignore[arg-type]
                        for k, d in enumerate(obstacles)]
        return ScanReport(msg.stamp_s, len(obstacles), 0, len(obstacles), 0, (), ())

    def tracks(self, confirmed_only: bool = True) -> list[TrackEstimate]:
        return list(self._tracks)

    def predict_to(self, t_s: float, confirmed_only: bool = True) -> list[TrackEstimate]:
        return list(self._tracks)


class NorthPolicy:
    """Always asks for the move north."""

    def act(self, obs: np.ndarray, greedy: bool = True, rng: np.random.Generator | None = None,
            agent_index: int | None = None) -> np.ndarray:
        return np.array(NORTH)


def _uav_ned_m() -> np.ndarray:
    return world_to_ned_m(np.array([7.0, 5.0, 1.5]), MPU)


def _scan(stamp_s: float, radius_m: float | None) -> RadarMessage:
    """One obstacle 0.6 units north of the UAV (a 0.2-unit step north ends within d_s of a
    0.3-unit sphere; the step south does not), and one target, which no tracker takes."""
    centre = _uav_ned_m() + np.array([0.6 * MPU, 0.0, 0.0])
    return RadarMessage(stamp_s=stamp_s, uav=0, detections=(
        RadarDetection(kind="obstacle", pos_ned_m=tuple(centre.tolist()), pos_sigma_m=0.5, radius_m=radius_m),
        RadarDetection(kind="target", pos_ned_m=(1.0, 2.0, -3.0), pos_sigma_m=0.5)))


def _inputs(obstacles: list) -> DecisionInputs:  # type: ignore[type-arg]
    return DecisionInputs(pos_ned_m=_uav_ned_m(), vel_ned_m_s=np.zeros(3), obstacles=obstacles, peers=[],
                          visits=np.zeros(PAPER.space.grid_shape, np.int32), found_targets=0, step=3)


def test_both_shipped_trackers_and_the_test_tracker_satisfy_the_protocol() -> None:
    assert isinstance(LastScanTracker(), Tracker)
    assert isinstance(ObstacleTracker(), Tracker)
    assert set(TRACKERS) >= {"imm", "cv"}
    assert make_tracker("cv", TrackerConfig()).config.model == "cv"  # type: ignore[attr-defined]
    assert make_tracker("imm", TrackerConfig(model="cv")).config.model == "imm"  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"unknown tracker 'kalman9'.*imm, cv"):
        make_tracker("kalman9", TrackerConfig())


def test_a_tracker_written_here_drives_the_obstacle_path_and_the_reflex() -> None:
    tracker = LastScanTracker()
    obstacles = TrackedObstacles(tracker, radar_range_m=40.0, default_radius_m=0.3 * MPU)
    report = obstacles.ingest(_scan(100.0, radius_m=None), sensor_pos_m=_uav_ned_m())
    assert report is not None and report.detections == 1  # the target is not the tracker's
    assert tracker.scans == [(100.0, tuple(_uav_ned_m().tolist()), 40.0)]
    estimates = obstacles.estimates(100.25)
    assert len(estimates) == 1 and obstacles.confirmed() == 1
    assert estimates[0].radius_m == pytest.approx(0.3 * MPU)  # no radius seen: the default
    np.testing.assert_allclose(estimates[0].pos_ned_m, _uav_ned_m() + [0.6 * MPU, 0.0, 0.0])

    maker = DecisionMaker(PAPER, NorthPolicy(), uav=0)
    free = maker.decide(_inputs([]))
    blocked = maker.decide(_inputs(estimates))
    assert free.safe_vel_ned_m_s[0] > 0 and free.safety_fired == []
    assert blocked.safety_fired == ["obstacle_reflex"]
    np.testing.assert_allclose(blocked.safe_vel_ned_m_s, -free.safe_vel_ned_m_s)
    # the tracker's obstacle is in the policy's observation too
    assert not np.array_equal(free.observation, blocked.observation)


def test_the_runner_flies_on_the_tracker_it_is_given() -> None:
    tracker = LastScanTracker()
    runner = AgentRunner(PAPER, NorthPolicy(), link=None, bus=None, tracker=tracker,  # type: ignore[arg-type]
                         options=AgentOptions(uav=0), clock=SwarmClock(), events=EventLog(None))
    assert runner.obstacles.tracker is tracker
    runner.obstacles.ingest(_scan(5.0, radius_m=2.0), sensor_pos_m=_uav_ned_m())
    assert [o.radius_m for o in runner.obstacles.estimates(5.0)] == [2.0]
    assert runner.obstacles.radar_range_m == pytest.approx(PAPER.uav.radar_range * MPU)
