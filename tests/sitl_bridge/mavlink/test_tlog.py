"""tlogs: pymavlink reads them to the end, they hold the flight (traffic in and out), a
SIGTERM closes them cleanly and a SIGKILL loses at most the last record."""

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.tlog import TlogWriter
from tests.harness.sitl_harness import PX4_HOLD, MavClient, running_sitl
from tests.harness.waiting import wait_until

REPO = Path(__file__).resolve().parents[3]  # the repository root (python -m sitl_bridge runs there)


def read_tlog(path: Path) -> tuple[list, int]:
    """All messages of a tlog and the count of bad records, read with mavutil."""
    log = mavutil.mavlink_connection(str(path), robust_parsing=True)
    messages, bad = [], 0
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        if msg.get_type() == "BAD_DATA":
            bad += 1
        else:
            messages.append(msg)
    log.close()
    return messages, bad


def test_writer_records_timestamp_and_frame(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(enc)
    with TlogWriter(tmp_path / "sub" / "a.tlog") as tlog:
        tlog.write(frame, 1_700_000_000_000_000)
    data = (tmp_path / "sub" / "a.tlog").read_bytes()
    assert data[:8] == (1_700_000_000_000_000).to_bytes(8, "big") and data[8:] == frame
    messages, bad = read_tlog(tmp_path / "sub" / "a.tlog")
    assert bad == 0 and [m.get_type() for m in messages] == ["HEARTBEAT"]
    assert messages[0]._timestamp == pytest.approx(1_700_000_000.0)


@pytest.mark.network
def test_tlog_holds_the_flight_both_directions(tmp_path):
    client = MavClient()
    try:
        with running_sitl([client.port], speed=4.0, tlog_dir=tmp_path):
            client.conn.wait_heartbeat(timeout=10)
            client.wait_type("SYS_STATUS", lambda m: m.onboard_control_sensors_health
                             & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
            assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mavlink.MAV_RESULT_ACCEPTED
            client.wait_type("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD and m.base_mode & 128)
    finally:
        client.close()
    messages, bad = read_tlog(tmp_path / "vehicle1.tlog")
    assert bad == 0
    by_type: dict[str, list] = {}
    for m in messages:
        by_type.setdefault(m.get_type(), []).append(m)
    commands_in = [m for m in by_type["COMMAND_LONG"] if m.get_srcSystem() == 255]
    assert [c.command for c in commands_in] == [mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF]
    acks = [a.command for a in by_type["COMMAND_ACK"] if a.get_srcSystem() == 1]
    assert acks == [mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF]
    assert any(h.base_mode & 128 for h in by_type["HEARTBEAT"])
    assert max(p.relative_alt for p in by_type["GLOBAL_POSITION_INT"]) > 2000
    stamps = [m._timestamp for m in messages]
    assert stamps == sorted(stamps)


def _spawn_sitl(tmp_path: Path, client_port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sitl_bridge", "sitl", "--scenario", "paper", "--vehicles", "2",
           "--bind-host", "127.0.0.1", "--bind-base-port", "0", "--base-port", str(client_port),
           "--tlog-dir", str(tmp_path), "--speed", "2"]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


@pytest.mark.network
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_tlog_survives_the_process_ending(tmp_path, sig):
    client = MavClient()  # vehicle 1 sends here; vehicle 2 to the next port (no listener needed)
    proc = _spawn_sitl(tmp_path, client.port)
    try:
        client.conn.wait_heartbeat(timeout=20)
        tlog = tmp_path / "vehicle1.tlog"
        wait_until(lambda: tlog.exists() and tlog.stat().st_size >= 20_000, 20.0, f"{tlog} to grow to 20000 bytes")
        proc.send_signal(sig)
        rc = proc.wait(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        client.close()
    if sig == signal.SIGTERM:
        assert rc == 0, proc.stderr.read().decode()
    for name in ("vehicle1.tlog", "vehicle2.tlog"):
        messages, bad = read_tlog(tmp_path / name)
        assert len(messages) > 100
        assert bad <= (0 if sig == signal.SIGTERM else 1)
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE"} <= {m.get_type() for m in messages}
