"""Team-message latency, late count, per-peer gaps and windows of :class:`BusTiming`."""

from __future__ import annotations

import pytest

from sitl_bridge.agent.bus_timing import BusTiming


def test_latency_percentiles_late_messages_and_the_largest_gap_of_one_peer() -> None:
    timing = BusTiming(late_s=0.1, window_s=10.0)
    for k in range(20):  # peer 1: every 0.5 s, 2 ms on the way; one 3 s silence after k = 9
        t = 0.5 * k + (3.0 if k >= 10 else 0.0)
        timing.record(1, t, t + 0.002)
    timing.record(2, 1.0, 1.3)  # one late message of peer 2
    d = timing.as_dict()
    assert d["team_received"] == 21 and d["team_late"] == 1
    assert d["latency_ms_p50"] == pytest.approx(2.0)
    assert d["max_gap_ms"] == pytest.approx(3500.0) and d["max_gap_uav"] == 1
    assert len(d["windows"]) == 2 and sum(w["messages"] for w in d["windows"]) == 21


def test_a_peer_that_left_does_not_count_its_absence_as_a_gap() -> None:
    timing = BusTiming()
    timing.record(3, 0.0, 0.001)
    timing.forget(3)
    timing.record(3, 30.0, 30.001)
    assert timing.as_dict()["max_gap_ms"] == 0.0
