"""The swarm clock: shared epochs agree, late-read messages do not pull the clock back."""

from __future__ import annotations

import itertools

import pytest

from sitl_bridge.agent.swarm_clock import SwarmClock, decision_phase_s


class _Fake:
    def __init__(self) -> None:
        self.unix_s = 1000.0
        self.mono_s = 50.0

    def unix(self) -> float:
        return self.unix_s

    def monotonic(self) -> float:
        return self.mono_s


def test_shared_epoch_gives_the_same_time_in_two_processes() -> None:
    a_src, b_src = _Fake(), _Fake()
    b_src.unix_s += 3.0  # started 3 s later
    b_src.mono_s = 7.0
    a = SwarmClock(speed=4.0, epoch_unix_s=990.0, unix=a_src.unix, monotonic=a_src.monotonic)
    b = SwarmClock(speed=4.0, epoch_unix_s=990.0, unix=b_src.unix, monotonic=b_src.monotonic)
    a_src.mono_s += 3.0  # both now at unix 1003
    assert abs(a.now() - b.now()) < 1e-9
    assert abs(a.now() - (990.0 + 13.0 * 4.0)) < 1e-9
    assert abs(a.wall_seconds(2.0) - 0.5) < 1e-12


def test_a_message_read_late_does_not_pull_the_clock_back() -> None:
    src = _Fake()
    clock = SwarmClock(speed=1.0, resync_s=0.25, unix=src.unix, monotonic=src.monotonic)
    heard = clock.now()
    stamp = heard  # stamped and heard at once ...
    src.mono_s += 0.5  # ... but read from the queue half a second later
    clock.observe(stamp, heard)
    assert clock.resyncs == 0 and abs(clock.now() - (stamp + 0.5)) < 1e-9
    clock.observe(stamp)  # without the heard time it would have been wrongly pulled back
    assert clock.resyncs == 1 and abs(clock.now() - stamp) < 1e-9


def test_an_offset_clock_is_followed() -> None:
    src = _Fake()
    clock = SwarmClock(speed=2.0, unix=src.unix, monotonic=src.monotonic)
    clock.observe(clock.now() + 10.0, clock.now())
    assert clock.resyncs == 1
    before = clock.now()
    src.mono_s += 1.0
    assert abs(clock.now() - before - 2.0) < 1e-9


def test_wall_until_phase_waits_for_the_next_slot_at_the_clock_speed() -> None:
    src = _Fake()
    clock = SwarmClock(speed=2.0, epoch_unix_s=1000.0, unix=src.unix, monotonic=src.monotonic)  # swarm now 1000.0
    assert clock.wall_until_phase(0.1, 0.5) == pytest.approx(0.05)  # 0.1 swarm s at speed 2
    src.mono_s += 0.1  # swarm 1000.2: the slot at 1000.1 is past, the next is 1000.6
    assert clock.wall_until_phase(0.1, 0.5) == pytest.approx(0.2)


@pytest.mark.parametrize("n_uav", [1, 3, 16, 32])
def test_a_team_of_known_size_decides_evenly_spread_over_the_step(n_uav: int) -> None:
    step_s = 0.5
    phases = [decision_phase_s(uav, step_s, n_uav) for uav in range(n_uav)]
    gaps = [b - a for a, b in itertools.pairwise(phases)] + [step_s - phases[-1] + phases[0]]
    assert phases[0] == 0.0 and gaps == pytest.approx([step_s / n_uav] * n_uav)
    with pytest.raises(ValueError, match="not one of a team of"):
        decision_phase_s(n_uav, step_s, n_uav)
