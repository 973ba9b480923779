"""The PX4 personality's streams thinned to a link's data rate as ``Mavlink::update_rate_mult``
thins them (sitl_bridge/autopilot/telemetry.py); ArduCopter's are not."""

from __future__ import annotations

import pytest

from sitl_bridge.autopilot.arducopter_handler import ArduCopterStreamSchedule
from sitl_bridge.autopilot.telemetry import (
    GLOBAL_POSITION_INT,
    HEARTBEAT,
    MIN_RATE_MULTIPLIER,
    StreamSchedule,
    frame_bytes,
)


def _bytes_per_s(schedule: StreamSchedule, *, constant: bool) -> float:
    return sum(frame_bytes(m) / i for m, i in schedule.interval_s.items()
               if i is not None and (m == HEARTBEAT) == constant)


def test_the_multiplier_is_the_data_rate_left_over_the_other_streams_and_spares_the_heartbeat() -> None:
    schedule = StreamSchedule()
    assert schedule.rate_mult == 1.0
    data_rate = 57600 / 20  # PX4's share of a 57600-baud line
    schedule.limit_data_rate(data_rate)
    expected = (data_rate - _bytes_per_s(schedule, constant=True)) / _bytes_per_s(schedule, constant=False)
    assert schedule.rate_mult == pytest.approx(expected) and 0 < expected < 1
    assert schedule.effective_interval_s(HEARTBEAT) == schedule.interval_s[HEARTBEAT]
    assert schedule.effective_interval_s(GLOBAL_POSITION_INT) == pytest.approx(0.02 / expected)
    due = [schedule.due(k * 0.01) for k in range(1000)]  # 10 s of 100 Hz ticks
    sent = sum(GLOBAL_POSITION_INT in d for d in due)
    assert sent == pytest.approx(10 * 50 * expected, abs=2)
    assert sum(HEARTBEAT in d for d in due) == 10


def test_slower_requested_streams_lift_the_multiplier_and_it_never_goes_below_px4s_floor() -> None:
    schedule = StreamSchedule()
    schedule.limit_data_rate(57600 / 20)
    for msgid, interval in list(schedule.interval_s.items()):
        if interval is not None and msgid != HEARTBEAT:
            assert schedule.set_interval_us(msgid, 1e6, 0.0)  # everything at 1 Hz fits: no thinning
    assert schedule.rate_mult == 1.0
    schedule.limit_data_rate(1.0)  # one byte a second: less than the heartbeat alone
    assert schedule.rate_mult == MIN_RATE_MULTIPLIER
    schedule.limit_data_rate(None)
    assert schedule.rate_mult == 1.0


def test_arducopter_keeps_the_rates_its_client_asked_for() -> None:
    schedule = ArduCopterStreamSchedule()
    schedule.set_rate_hz(GLOBAL_POSITION_INT, 50.0, 0.0)
    schedule.limit_data_rate(57600 / 20)
    assert schedule.rate_mult == 1.0 and schedule.effective_interval_s(GLOBAL_POSITION_INT) == pytest.approx(0.02)
