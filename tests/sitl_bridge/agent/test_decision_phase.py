"""The agent's decision loop keeps its UAV's phase of the step (issue 15): it waits for its slot
on the swarm clock, decides every step there, and after a step that overran decides at once
and then goes back to its slot. The loop runs on a manual clock (a :class:`SwarmClock` at
speed 2 over a monotonic source the test advances; waiting advances it), so the timings are
exact on any machine; the decision itself is replaced by a recorder."""

from __future__ import annotations

import itertools

import pytest

from sim.scenario import load_scenario
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.runner import AgentRunner, AgentSummary
from sitl_bridge.agent.swarm_clock import SwarmClock, decision_phase_s
from sitl_bridge.agent.tick_profile import TickProfiler

SPEED = 2.0
EXACT_S = 1e-9


class ManualTime:
    """A monotonic clock that moves only when the loop waits or a decision takes time."""

    def __init__(self) -> None:
        self.now_s = 50.0

    def read(self) -> float:
        return self.now_s


class WaitingAdvancesTime:
    """The runner's stop event, never set: ``wait(t)`` lets ``t`` wall seconds pass."""

    def __init__(self, manual: ManualTime) -> None:
        self.manual = manual

    def is_set(self) -> bool:
        return False

    def wait(self, timeout_s: float) -> bool:
        assert timeout_s >= 0.0
        self.manual.now_s += timeout_s
        return False


def _offset_s(t_s: float, phase_s: float, step_s: float) -> float:
    """How far after its phase slot (swarm s, in [-step/2, step/2)) swarm time ``t_s`` lies."""
    return (t_s - phase_s + step_s / 2) % step_s - step_s / 2


def _run_loop(uav: int, ticks: int, slow_tick: int | None = None,
              decision_wall_s: float = 0.004) -> tuple[list[float], float]:
    """Run AgentRunner._loop for ``ticks`` decisions of ``decision_wall_s`` each; the
    ``slow_tick``-th takes 1.4 steps instead. Returns the swarm time of each decision's start."""
    scenario = load_scenario("paper")
    step_s = scenario.space.step_s
    manual = ManualTime()
    runner = object.__new__(AgentRunner)  # only what _loop reads: no link, no bus
    runner.scenario = scenario
    runner.options = AgentOptions(uav=uav)
    runner.clock = SwarmClock(speed=SPEED, unix=lambda: 1_000.123, monotonic=manual.read)
    runner.stop_event = WaitingAdvancesTime(manual)  # type: ignore[assignment]
    runner.summary = AgentSummary(uav=uav)
    runner._profile = TickProfiler(uav, "")  # not profiled
    runner.start_s = runner.clock.now()
    stamps: list[float] = []

    def tick() -> bool:
        stamps.append(runner.clock.now())
        slow = len(stamps) == slow_tick
        manual.now_s += runner.clock.wall_seconds(1.4 * step_s) if slow else decision_wall_s
        return len(stamps) >= ticks

    runner._tick = tick  # type: ignore[method-assign]
    runner._loop()
    return stamps, step_s


@pytest.mark.parametrize("uav", [1, 3])
def test_every_decision_starts_at_the_uavs_phase_of_the_step(uav: int) -> None:
    stamps, step_s = _run_loop(uav, ticks=6)
    phase_s = decision_phase_s(uav, step_s, load_scenario("paper").n_uav)  # 4 UAVs: a quarter step apart
    assert phase_s == pytest.approx(uav * step_s / 4)
    offsets = [_offset_s(t, phase_s, step_s) for t in stamps]
    assert all(abs(off) <= EXACT_S for off in offsets), offsets
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert gaps == pytest.approx([step_s] * 5, abs=EXACT_S)


def test_after_an_overrun_it_decides_at_once_then_goes_back_to_its_slot() -> None:
    stamps, step_s = _run_loop(3, ticks=6, slow_tick=2)
    phase_s = decision_phase_s(3, step_s, load_scenario("paper").n_uav)
    assert stamps[2] - stamps[1] == pytest.approx(1.4 * step_s, abs=EXACT_S)  # the next one follows at once
    assert abs(_offset_s(stamps[2], phase_s, step_s)) > 0.1 * step_s  # off the grid while catching up ...
    for t in stamps[3:]:  # ... and back on it from the next decision, with no burst in between
        assert abs(_offset_s(t, phase_s, step_s)) <= EXACT_S, stamps
    assert stamps[3] - stamps[2] == pytest.approx(0.6 * step_s, abs=EXACT_S)
