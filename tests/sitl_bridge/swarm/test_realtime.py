"""The real-time verdict of a swarm run and its worst figures (issue 15)."""

from __future__ import annotations

from sitl_bridge.swarm.realtime import RealTimeBounds, real_time_figures


def _summary(p99: float, cpu: float = 0.05, bus_p99: float = 4.0, gap: float = 600.0) -> dict:
    return {"steps": 40, "latency_ms_p50": p99 / 4, "latency_ms_p99": p99, "search_cpu_fraction": cpu,
            "rss_peak_mb": 120.0, "bus_timing": {"latency_ms_p50": 1.0, "latency_ms_p99": bus_p99,
                                                 "max_gap_ms": gap, "team_late": 0, "team_received": 80}}


def test_holds_when_every_agent_and_vehicle_is_within_the_bounds() -> None:
    rt = real_time_figures([_summary(8.0), _summary(19.9)], [20.1, 19.5], {"server": {"cpu_fraction": 0.2}})
    assert rt["holds_real_time"] is True
    assert rt["decision_ms_p99_worst"] == 19.9 and rt["setpoint_hz_slowest"] == 19.5
    assert rt["server_cpu_fraction"] == 0.2 and rt["bus_team_received"] == 160


def test_one_slow_agent_one_thin_stream_or_one_silent_agent_breaks_it_and_is_named() -> None:
    assert real_time_figures([_summary(8.0), _summary(21.0)], [20.0, 20.0], {})["decision_ms_p99_worst"] == 21.0
    assert not real_time_figures([_summary(8.0), _summary(21.0)], [20.0, 20.0], {})["holds_real_time"]
    thin = real_time_figures([_summary(8.0), _summary(8.0)], [20.0, 18.9], {})
    assert not thin["holds_real_time"] and thin["setpoint_hz_slowest"] == 18.9
    assert not real_time_figures([_summary(8.0), None], [20.0, 20.0], {})["holds_real_time"]
    assert not real_time_figures([_summary(8.0), _summary(8.0)], [20.0, None], {})["holds_real_time"]


def test_sped_up_runs_compare_setpoints_and_bus_figures_in_wall_time() -> None:
    # at speed 2 the tlog's swarm seconds run twice as fast: 10 setpoints per swarm second is 20 Hz
    rt = real_time_figures([_summary(8.0, bus_p99=8.0)], [10.0], {}, speed=2.0,
                           bounds=RealTimeBounds(decision_p99_ms=20.0))
    assert rt["holds_real_time"] and rt["setpoint_hz_slowest"] == 20.0 and rt["bus_latency_ms_p99_worst"] == 4.0
    # and 20 per swarm second at speed 2 would be 40 Hz, not 10 (the report once divided)
    assert real_time_figures([_summary(8.0)], [20.0], {}, speed=2.0)["setpoint_hz_slowest"] == 40.0


def test_a_server_that_fell_behind_the_wall_clock_does_not_hold_real_time() -> None:
    agents, rates = [_summary(8.0)], [20.0]
    lagging = real_time_figures(agents, rates, {}, server_stats={"real_time_factor": 0.6, "lag_resets": 12})
    assert not lagging["holds_real_time"] and lagging["server_real_time_factor"] == 0.6
    assert real_time_figures(agents, rates, {}, server_stats={"real_time_factor": 0.99})["holds_real_time"]


def _log(first_s: float, last_s: float, outcome: str, slow_at_s: dict[float, float] | None = None) -> list[dict]:
    """An agent's event records: a decision every 0.5 s from first_s to last_s (5 ms each, or
    slow_at_s[t] ms), then its summary (with ``outcome``, and the whole run's p99)."""
    slow = slow_at_s or {}
    times = [first_s + 0.5 * k for k in range(round((last_s - first_s) / 0.5) + 1)]
    summary = {**_summary(max([5.0, *slow.values()])), "outcome": outcome, "kind": "summary", "t_s": last_s + 0.1}
    return [{"t_s": t, "kind": "decision", "latency_ms": slow.get(t, 5.0)} for t in times] + [summary]


def _summaries(logs: list[list[dict]]) -> list[dict | None]:
    """Each log's summary record (its last), None for a log that has none (a killed agent)."""
    return [log[-1] if log and log[-1]["kind"] == "summary" else None for log in logs]


def test_the_decisions_of_the_swarm_window_decide_and_the_whole_run_is_reported_beside() -> None:
    # agent 1 starts 2 s late; agent 0 ends first (its time limit) at 30 s; agent 1's decision at
    # 30.5 s, beside agent 0's teardown, took 300 ms: outside the window in which both flew
    logs = [_log(0.0, 30.0, "time limit"), _log(2.0, 31.0, "time limit", {30.5: 300.0, 10.0: 12.0})]
    summaries = _summaries(logs)
    rt = real_time_figures(summaries, [20.0, 20.0], {}, agent_logs=logs)
    assert rt["decision_window_s"] == 28.0 and rt["holds_real_time"]
    assert rt["decision_ms_p99_worst"] < 20.0 and rt["decision_ms_p99_worst_whole_run"] == 300.0
    assert not real_time_figures(summaries, [20.0, 20.0], {})["holds_real_time"]  # without the logs: the whole run
    # a slow decision inside the window counts
    logs[1] = _log(2.0, 31.0, "time limit", {20.0: 300.0})
    assert not real_time_figures(_summaries(logs), [20.0, 20.0], {}, agent_logs=logs)["holds_real_time"]


def test_a_failed_vehicle_or_a_killed_agent_does_not_close_the_window() -> None:
    # agent 0's vehicle failed at 10 s, agent 2 was killed (no summary) at 12 s: the others search
    # on, and agent 1's slow handover decision at 10.5 s is inside the window
    killed = _log(0.0, 12.0, "")[:-1]
    logs = [_log(0.0, 10.0, "vehicle failed"), _log(0.0, 30.0, "time limit", {10.5: 90.0}), killed,
            _log(0.0, 30.0, "time limit")]
    rt = real_time_figures(_summaries(logs), [20.0] * 4, {}, agent_logs=logs)
    assert rt["decision_window_s"] == 30.0 and rt["decision_ms_p99_worst"] > 20.0 and not rt["holds_real_time"]
    # the killed agent aside, the verdict is the window's: agent 1's slow decision breaks it
    survivors = [logs[0], logs[1], logs[3]]
    assert not real_time_figures(_summaries(survivors), [20.0] * 3, {}, agent_logs=survivors)["holds_real_time"]
