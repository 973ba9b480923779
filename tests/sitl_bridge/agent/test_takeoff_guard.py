"""The guarded take-off (sitl_bridge/agent/takeoff_guard.py): hold on the pad while the climb would
meet a track or a peer, take the climb over when the safety layer has to change it, done once up."""

from __future__ import annotations

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.agent.decision import safety_config_for
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate
from sitl_bridge.agent.takeoff_guard import (
    AVOIDANCE_RULES,
    CLIMB,
    DONE,
    GUIDE,
    HAND_OVER,
    HOLD,
    TAKE_OFF,
    TakeoffGuard,
)

SAFETY = safety_config_for(load_scenario("moving-targets"), brake_accel_m_s2=3.0)  # d_s 2 m, 0.5 s steps
PAD = np.array([10.0, 75.0, 0.0])  # local NED m, on the ground
ALTITUDE_M = 30.0
STILL = np.zeros(3)


def _guard(**kw: float) -> TakeoffGuard:
    return TakeoffGuard(SAFETY, ALTITUDE_M, **kw)


def _crossing(t_s: float) -> ObstacleEstimate:
    """A 3 m obstacle 4 m up, flying east at 2 m/s through the column: 12 m west of it at t = 0."""
    return ObstacleEstimate(PAD + np.array([0.0, -12.0 + 2.0 * t_s, -4.0]), np.array([0.0, 2.0, 0.0]), 3.0)


def test_a_clear_pad_takes_off_at_once() -> None:
    guard = _guard()
    step = guard.step(0.0, PAD, STILL, False, [], [])
    assert step.action == TAKE_OFF and guard.held_s == 0.0 and guard.phase == "climb"
    far = ObstacleEstimate(PAD + np.array([0.0, 60.0, -10.0]), np.zeros(3), 3.0)  # static, far
    assert _guard().step(0.0, PAD, STILL, False, [far], []).action == TAKE_OFF


def test_the_pad_holds_while_an_obstacle_crosses_the_column_and_takes_off_once_it_has_passed() -> None:
    guard = _guard()
    actions = []
    for k in range(40):  # 20 s in 0.5 s steps
        t = 0.5 * k
        step = guard.step(t, PAD, STILL, False, [_crossing(t)], [])
        actions.append(step.action)
        if step.action == TAKE_OFF:
            break
    assert actions[0] == HOLD
    assert actions[-1] == TAKE_OFF
    # it went once the obstacle was past the column, flying away: a climb from then on at the
    # guard's rate keeps more than d_s from its surface all the way up
    t_go = 0.5 * (len(actions) - 1)
    assert _crossing(t_go).pos_ned_m[1] > PAD[1]
    assert guard.held_s == pytest.approx(t_go)
    for t in np.arange(t_go, t_go + ALTITUDE_M / 1.5, 0.1):
        uav = PAD + np.array([0.0, 0.0, -1.5 * (t - t_go)])
        obstacle = _crossing(t)
        assert np.linalg.norm(uav - obstacle.pos_ned_m) - obstacle.radius_m > SAFETY.avoid_distance_m
    # and it would not have gone a step earlier: that climb comes within d_s
    t_early = t_go - 0.5
    closest = min(np.linalg.norm(PAD + np.array([0.0, 0.0, -1.5 * (t - t_early)]) - _crossing(t).pos_ned_m) - 3.0
                  for t in np.arange(t_early, t_early + 4.0, 0.1))
    assert closest <= SAFETY.avoid_distance_m + 1.0 * 4.0  # within d_s plus the margin the guard allows for


def test_the_pad_holds_at_most_hold_max_s() -> None:
    blocking = ObstacleEstimate(PAD + np.array([0.0, 0.0, -6.0]), np.zeros(3), 3.0)  # parked over the pad
    guard = _guard(hold_max_s=5.0)
    steps = [guard.step(0.5 * k, PAD, STILL, False, [blocking], []).action for k in range(12)]
    assert steps[:10] == [HOLD] * 10 and steps[10] == TAKE_OFF  # at 5.0 s


def test_a_peer_hovering_over_the_pad_holds_it() -> None:
    peer = PeerEstimate(PAD + np.array([0.0, 0.0, -2.0]), np.zeros(3))
    guard = _guard()
    step = guard.step(0.0, PAD, STILL, False, [], [peer])
    assert step.action == HOLD and AVOIDANCE_RULES.intersection(step.fired)


def test_the_climb_is_taken_over_when_an_obstacle_comes_at_it_then_guided_until_up() -> None:
    guard = _guard()
    assert guard.step(0.0, PAD, STILL, False, [], []).action == TAKE_OFF
    at = PAD + np.array([0.0, 0.0, -12.0])  # 12 m up, climbing at 1.5 m/s
    climbing = np.array([0.0, 0.0, -1.5])
    assert guard.step(8.0, at, climbing, False, [], []).action == CLIMB
    # a 4 m obstacle 16 m up and 3 m north, closing on the column
    threat = ObstacleEstimate(at + np.array([3.0, 0.0, -4.5]), np.array([-1.0, 0.0, 0.0]), 4.0)
    step = guard.step(8.5, at, climbing, False, [threat], [])
    assert step.action == HAND_OVER and "obstacle_reflex" in step.fired and guard.guided
    assert step.vel_ned_m_s[2] >= 0.0 or step.vel_ned_m_s[0] < 0  # not up into it: down, or away south
    assert step.clearance_m <= SAFETY.avoid_distance_m
    gone = guard.step(9.0, at, step.vel_ned_m_s, False, [], [])
    assert gone.action == GUIDE and gone.vel_ned_m_s[2] < 0  # the climb again once clear
    assert guard.step(30.0, PAD + np.array([0.0, 0.0, -29.0]), STILL, True, [], []).action == DONE


def test_an_unthreatened_climb_is_left_to_the_autopilot() -> None:
    guard = _guard()
    guard.step(0.0, PAD, STILL, False, [], [])
    beside = ObstacleEstimate(PAD + np.array([0.0, 40.0, -10.0]), np.zeros(3), 3.0)
    for k in range(1, 40):
        at = PAD + np.array([0.0, 0.0, -0.75 * k])
        assert guard.step(0.5 * k, at, np.array([0.0, 0.0, -1.5]), False, [beside], []).action == CLIMB
    assert not guard.guided
    assert guard.step(20.0, PAD + np.array([0.0, 0.0, -30.0]), STILL, True, [beside], []).action == DONE


@pytest.mark.parametrize("bad", [{"climb_m_s": 0.0}, {"pad_lookahead_s": -1.0}, {"hold_max_s": -1.0},
                                 {"altitude_m": 0.0}])
def test_bad_limits_are_refused_by_name(bad: dict[str, float]) -> None:
    kw = {"altitude_m": ALTITUDE_M, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        TakeoffGuard(SAFETY, **kw)


def test_the_pad_waits_for_the_tracker_to_settle_before_judging_the_climb() -> None:
    guard = _guard(settle_s=2.0)
    steps = [guard.step(0.5 * k, PAD, STILL, False, [], []) for k in range(5)]
    assert [s.action for s in steps] == [HOLD] * 4 + [TAKE_OFF]
    assert {s.reason for s in steps[:4]} == {"settling"} and steps[4].reason == "clear"
    with pytest.raises(ValueError, match="hold_max_s"):
        TakeoffGuard(SAFETY, ALTITUDE_M, settle_s=5.0, hold_max_s=2.0)
