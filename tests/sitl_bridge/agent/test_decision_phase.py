"""The agent's decision loop keeps its UAV's phase of the step (issue 15): it waits for its slot
on the swarm clock, decides every step there, and after a step that overran decides at once
and then goes back to its slot. Real time (a real :class:`SwarmClock` at speed 2), the decision
itself replaced by a recorder."""

from __future__ import annotations

import itertools
import threading
import time

import pytest

from sim.scenario import load_scenario
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.runner import AgentRunner, AgentSummary
from sitl_bridge.agent.swarm_clock import SwarmClock, decision_phase_s

SPEED = 2.0
#: swarm seconds a decision may start after its slot: a wake-up on a loaded machine (40 ms wall)
LATE_S = 0.08


def _offset_s(t_s: float, phase_s: float, step_s: float) -> float:
    """How far after its phase slot (swarm s, in [-step/2, step/2)) swarm time ``t_s`` lies."""
    return (t_s - phase_s + step_s / 2) % step_s - step_s / 2


def _run_loop(uav: int, ticks: int, slow_tick: int | None = None) -> tuple[list[float], float]:
    """Run AgentRunner._loop for ``ticks`` decisions; the ``slow_tick``-th takes 1.4 steps."""
    scenario = load_scenario("paper")
    runner = object.__new__(AgentRunner)  # only what _loop reads: no link, no bus
    runner.scenario = scenario
    runner.options = AgentOptions(uav=uav)
    runner.clock = SwarmClock(speed=SPEED)
    runner.stop_event = threading.Event()
    runner.summary = AgentSummary(uav=uav)
    runner.start_s = runner.clock.now()
    stamps: list[float] = []

    def tick() -> bool:
        stamps.append(runner.clock.now())
        if len(stamps) == slow_tick:
            time.sleep(runner.clock.wall_seconds(1.4 * scenario.space.step_s))
        return len(stamps) >= ticks

    runner._tick = tick  # type: ignore[method-assign]
    runner._loop()
    return stamps, scenario.space.step_s


@pytest.mark.parametrize("uav", [1, 6])
def test_every_decision_starts_at_the_uavs_phase_of_the_step(uav: int) -> None:
    stamps, step_s = _run_loop(uav, ticks=6)
    phase_s = decision_phase_s(uav, step_s)
    offsets = [_offset_s(t, phase_s, step_s) for t in stamps]
    assert all(-1e-3 <= off <= LATE_S for off in offsets), offsets
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert all(abs(g - step_s) <= LATE_S for g in gaps), gaps


def test_after_an_overrun_it_decides_at_once_then_goes_back_to_its_slot() -> None:
    stamps, step_s = _run_loop(3, ticks=6, slow_tick=2)
    phase_s = decision_phase_s(3, step_s)
    late = stamps[2] - stamps[1]  # the overrun decision took 1.4 steps: the next one follows at once
    assert 1.4 * step_s - 1e-3 <= late <= 1.4 * step_s + LATE_S, late
    assert _offset_s(stamps[2], phase_s, step_s) > LATE_S  # off the grid while catching up ...
    for t in stamps[3:]:  # ... and back on it from the next decision, with no burst in between
        assert -1e-3 <= _offset_s(t, phase_s, step_s) <= LATE_S, stamps
    assert stamps[3] - stamps[2] >= 0.5 * step_s
