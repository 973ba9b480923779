"""``swarmsearch bench swarm``: the whole swarm per team size, as deployed (issue 15).

The default suite flies 4 and 8 UAVs of ``swarm32`` for a few seconds each (real server, one
real agent process per UAV over MAVSDK and zenoh); the 32-UAV run is marked slow. Checked:
every agent decided and reported its figures, the verdict agrees with the figures and the
bounds, every agent's BLAS pools have one thread, and the stream rates the agents asked for
(SET_MESSAGE_INTERVAL through MAVSDK) are what the vehicles send, in the server's tlogs.
On a shared 2-core machine ``holds_real_time`` may be false: the test asserts the verdict is
consistent, and prints the figures, rather than asserting the machine is idle.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.swarm.tlogs import iter_frames
from tests.harness.swarm_harness import REPO
from tests.harness.waiting import interrupt_when_ready

pytestmark = [pytest.mark.network]


def _bench(sizes: str, seconds: float, out: Path, timeout_s: float) -> dict:
    proc = subprocess.run([sys.executable, "-m", "sitl_bridge", "bench", "swarm", "--uavs", sizes, "--seconds",
                           str(seconds), "--json", "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout_s, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # every agent ends at its --max-mission-s (exit 1 after its summary): an end in order, no crash
    assert "ended abnormally" not in proc.stderr, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _rates_late_hz(tlog: Path, sysid: int, last_s: float = 4.0) -> Counter:
    """Messages per second the vehicle sent over the last ``last_s`` swarm seconds of its tlog."""
    sent = [(t, msgid) for t, src, msgid, _ in iter_frames(tlog.read_bytes()) if src == sysid]
    end = sent[-1][0]
    return Counter({k: v / last_s for k, v in Counter(m for t, m in sent if t > end - last_s).items()})


def _check_size(run: dict, n: int, seconds: float) -> None:
    assert run["uavs"] == n and run["agents_deciding"] == n and run["agents_failed"] == []
    assert run["scenario"] == ("swarm32" if n == 32 else f"swarm32-{n}uav")
    bounds = run["bounds"]
    within = (run["decision_ms_p99_worst"] <= bounds["decision_p99_ms"]
              and run["setpoint_hz_slowest"] >= bounds["setpoint_hz_min"]
              and run["server_real_time_factor"] >= bounds["server_real_time_factor_min"])
    assert run["holds_real_time"] is within
    # the swarm window: every agent deciding, inside each agent's search (it ends at the first orderly end)
    assert 0.0 < run["decision_window_s"] <= seconds + 0.5 and run["decision_ms_p99_worst_whole_run"] is not None
    assert 0 < run["agent_cpu_fraction_max"] < 1.0 and run["server_cpu_fraction"] is not None
    assert run["agent_rss_mb_max"] > 20 and run["bus_team_received"] > 0
    assert run["bus_latency_ms_p50_worst"] is not None and run["bus_latency_ms_p50_worst"] >= 0
    out = Path(run["out_dir"])
    for uav in range(n):
        summary = next(r for r in reversed(read_events(out / f"agent{uav}.jsonl")) if r["kind"] == "summary")
        assert summary["blas_threads"] and set(summary["blas_threads"].values()) == {1}, summary["blas_threads"]
    rates = _rates_late_hz(out / "tlogs" / "vehicle1.tlog", 1)
    assert 7.0 <= rates[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] <= 13.0, rates  # asked: 10 Hz (PX4 default 50)
    assert rates[mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] <= 7.0, rates  # asked: 5 Hz
    assert rates[mavlink.MAVLINK_MSG_ID_ATTITUDE] <= 1.0, rates  # asked: 0.1 Hz
    assert rates[mavlink.MAVLINK_MSG_ID_HEARTBEAT] >= 0.5  # the control: streams not asked about keep theirs


def test_bench_swarm_4_and_8_uavs(tmp_path: Path) -> None:
    result = _bench("4,8", 8.0, tmp_path, timeout_s=600)
    print("bench swarm 4,8:", json.dumps(result, default=str))  # noqa: T201
    assert result["scenario"] == "swarm32" and [r["uavs"] for r in result["sizes"]] == [4, 8]
    assert result["interrupted"] is False
    saved = json.loads((tmp_path / "bench_swarm.json").read_text())  # the file people open
    assert [r["uavs"] for r in saved["sizes"]] == [4, 8] and saved["interrupted"] is False
    for run, n in zip(result["sizes"], (4, 8), strict=True):
        _check_size(run, n, 8.0)
    held = [r["uavs"] for r in result["sizes"] if r["holds_real_time"]]
    assert result["largest_realtime_uavs"] == (max(held) if held else 0)


def _deciding(events: Path) -> bool:
    return events.exists() and any(r["kind"] == "decision" for r in read_events(events))


@pytest.mark.slow
def test_ctrl_c_stops_the_whole_bench_and_keeps_the_sizes_done(tmp_path: Path) -> None:
    """SIGINT while the first of two sizes flies: that swarm stops in order, the second never
    starts, the result (stdout and ``--out``'s bench_swarm.json) says interrupted, exit 130."""
    returncode, stdout, stderr = interrupt_when_ready(
        [sys.executable, "-m", "sitl_bridge", "bench", "swarm", "--uavs", "2,4", "--seconds", "120", "--json",
         "--out", str(tmp_path)], lambda: _deciding(tmp_path / "uavs2" / "agent1.jsonl"), "agent 1 of 2 to decide",
        cwd=str(REPO))
    assert returncode == 130, stderr[-3000:]
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result["interrupted"] is True and [r["uavs"] for r in result["sizes"]] == [2]
    assert result["sizes"][0]["stop_reason"] == "interrupted (SIGINT)"
    assert not (tmp_path / "uavs4").exists()
    saved = json.loads((tmp_path / "bench_swarm.json").read_text())
    assert saved["interrupted"] is True and saved["sizes"][0]["stop_reason"] == "interrupted (SIGINT)"
    assert "4 not flown" in stderr


@pytest.mark.slow
@pytest.mark.heavy
@pytest.mark.timeout(900)
def test_bench_swarm_32_uavs(tmp_path: Path) -> None:
    result = _bench("32", 30.0, tmp_path, timeout_s=880)
    print("bench swarm 32:", json.dumps(result, default=str))  # noqa: T201
    _check_size(result["sizes"][0], 32, 30.0)
