"""MAVLink 2 signing end to end on loopback UDP: ``swarmsearch sitl --signing-key`` vehicles
refuse unsigned, wrongly signed and replayed commands and setpoints (counted by reason), also
after a restart with the same state file; a signed pymavlink agent link arms and flies."""

from __future__ import annotations

import math
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.cli import main
from sitl_bridge.links import AutopilotLink, LinkError, open_link
from sitl_bridge.mavlink.signing import generate_key, write_key_file
from sitl_bridge.mavlink.signing_session import timestamp_at
from sitl_bridge.sitl.server import SitlServer
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import PX4_HOLD, VELOCITY_MASK, MavClient, running_sitl, wire_mode
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
OFFBOARD_MAIN_MODE = 6


def frame(msg: mavlink.MAVLink_message, key: bytes | None, *, timestamp: int | None = None) -> bytes:
    """``msg`` from a ground station (245/190), signed by pymavlink with ``key`` if given."""
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 7
        mav.signing.timestamp = timestamp_at(time.time()) if timestamp is None else timestamp
    return msg.pack(mav)


def arm_msg(arm: float = 1.0) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(1, 1, ARM, 0, arm, 0, 0, 0, 0, 0, 0)


def setpoint_msg(vn: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_MASK, 0, 0, 0, vn, 0, 0, 0, 0, 0, 0, 0)


class SignedClient(MavClient):
    """The harness's pymavlink client, signing with ``key`` and refusing unsigned frames."""

    def __init__(self, key: bytes) -> None:
        super().__init__()
        self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _m, _i: False)

    def raw(self, data: bytes, server: SitlServer) -> None:
        """Send bytes from this client's own socket (the vehicle answers this address)."""
        self.conn.port.sendto(data, server.addresses()[0])

    def acks(self, command: int, within_s: float) -> list[int]:
        """COMMAND_ACK results for ``command`` heard within ``within_s``."""
        results, deadline = [], time.monotonic() + within_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
            if msg is not None and msg.command == command:
                results.append(msg.result)
        return results


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    return write_key_file(tmp_path / "swarm.key", generate_key())


@pytest.fixture
def client(key_file: Path) -> Iterator[SignedClient]:
    from sitl_bridge.mavlink.signing import read_key_file

    c = SignedClient(read_key_file(key_file))
    try:
        yield c
    finally:
        c.close()


def signed_sitl(client: MavClient, key_file: Path, state: Path | None = None):  # type: ignore[no-untyped-def]
    from sitl_bridge.mavlink.signing import read_key_file

    return running_sitl([client.port], signing_key=read_key_file(key_file),
                        signing_state_path=state or key_file.with_name("sitl.state"), ready_after_s=0.2)


def armed(server: SitlServer) -> bool:
    return server.fleet.autopilots[0].state.armed


def test_unsigned_and_wrongly_signed_arm_and_setpoints_are_refused_and_counted(
        client: SignedClient, key_file: Path) -> None:
    with signed_sitl(client, key_file) as server:
        heartbeat = client.wait_type("HEARTBEAT", timeout_s=10.0)
        assert heartbeat.get_signed(), "the vehicle must sign what it sends"
        wait_until(lambda: server.fleet.autopilots[0].is_ready(server.sim_time_s), 10.0, "vehicle ready")

        client.raw(frame(arm_msg(), None), server)
        wait_until(lambda: server.rejects()["unsigned"] >= 1, 5.0, "the unsigned arm counted")
        client.raw(frame(arm_msg(), generate_key()), server)
        wait_until(lambda: server.rejects()["bad_signature"] >= 1, 5.0, "the wrongly signed arm counted")
        assert client.acks(ARM, 0.5) == [], "a refused command was answered"
        assert not armed(server)

        # 1 s of unsigned and wrongly signed setpoints: OFFBOARD must still be refused
        wrong = generate_key()
        for i in range(20):
            client.raw(frame(setpoint_msg(1.0), None if i % 2 else wrong), server)
            time.sleep(0.05)
        wait_until(lambda: server.rejects()["unsigned"] >= 11 and server.rejects()["bad_signature"] >= 11, 5.0,
                   "20 refused setpoints counted")
        assert client.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED  # signed: accepted
        assert armed(server)
        result = client.command(mavlink.MAV_CMD_DO_SET_MODE, 1, OFFBOARD_MAIN_MODE)
        assert result != mavlink.MAV_RESULT_ACCEPTED, "OFFBOARD accepted without a signed setpoint stream"

        # signed setpoints do reach the autopilot: OFFBOARD is now accepted
        result = None
        deadline = time.monotonic() + 5.0
        while result != mavlink.MAV_RESULT_ACCEPTED and time.monotonic() < deadline:
            for _ in range(5):
                client.velocity(0.0, 0.0, 0.0)
                time.sleep(0.05)
            result = client.command(mavlink.MAV_CMD_DO_SET_MODE, 1, OFFBOARD_MAIN_MODE)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        rejects = server.rejects()
        assert rejects["replay"] == 0 and rejects["stale_timestamp"] == 0
        assert rejects["unsigned"] == 11 and rejects["bad_signature"] == 11, dict(rejects)


def test_replayed_signed_command_is_refused(client: SignedClient, key_file: Path) -> None:
    from sitl_bridge.mavlink.signing import read_key_file

    key = read_key_file(key_file)
    with signed_sitl(client, key_file) as server:
        client.wait_type("HEARTBEAT", timeout_s=10.0)
        wait_until(lambda: server.fleet.autopilots[0].is_ready(server.sim_time_s), 10.0, "vehicle ready")
        captured = frame(arm_msg(), key)
        client.raw(captured, server)
        assert client.acks(ARM, 1.0) == [mavlink.MAV_RESULT_ACCEPTED]
        assert client.command(ARM, 0) == mavlink.MAV_RESULT_ACCEPTED  # disarm, signed by the client
        assert not armed(server)
        client.raw(captured, server)  # the captured arm again
        wait_until(lambda: server.rejects()["replay"] >= 1, 5.0, "the replay counted")
        assert client.acks(ARM, 0.5) == []
        assert not armed(server), "a replayed arm command armed the vehicle"
        assert server.rejects()["replay"] == 1


def test_restart_with_the_same_state_still_refuses_a_replay(client: SignedClient, key_file: Path,
                                                            tmp_path: Path) -> None:
    from sitl_bridge.mavlink.signing import read_key_file

    key, state = read_key_file(key_file), tmp_path / "vehicles.state"
    with signed_sitl(client, key_file, state) as server:
        client.wait_type("HEARTBEAT", timeout_s=10.0)
        wait_until(lambda: server.fleet.autopilots[0].is_ready(server.sim_time_s), 10.0, "vehicle ready")
        captured = frame(arm_msg(), key)
        client.raw(captured, server)
        assert client.acks(ARM, 1.0) == [mavlink.MAV_RESULT_ACCEPTED]
    assert stat.S_IMODE(state.stat().st_mode) == 0o600

    with signed_sitl(client, key_file, state) as server:  # a fresh process state, same key and file
        wait_until(lambda: server.fleet.autopilots[0].is_ready(server.sim_time_s), 10.0, "vehicle ready")
        client.raw(captured, server)
        wait_until(lambda: server.rejects()["replay"] >= 1, 5.0, "the replay after the restart counted")
        assert client.acks(ARM, 0.5) == []
        assert not armed(server), "a frame captured before the restart armed the vehicle"
        # the real client resynchronises from the vehicle's signed heartbeats and goes on
        client.wait_type("HEARTBEAT", timeout_s=5.0)
        assert client.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert server.rejects()["replay"] == 1


def test_sitl_command_checks_the_key_and_writes_its_state_next_to_it(key_file: Path, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    port = free_udp_port()
    args = ["sitl", "--vehicles", "1", "--no-obstacles", "--bind-host", "127.0.0.1", "--bind-base-port", "0",
            "--gcs-bind-base-port", "0", "--base-port", str(port), "--duration", "0.3"]
    assert main([*args, "--signing-key", str(key_file)]) == 0
    assert "signed" in capsys.readouterr().out
    state = key_file.with_name("swarm.key.sitl.state")
    assert state.is_file() and stat.S_IMODE(state.stat().st_mode) == 0o600
    key_file.chmod(0o644)
    assert main([*args, "--signing-key", str(key_file)]) == 2
    assert "chmod 600" in capsys.readouterr().err
    assert main([*args, "--signing-state", str(tmp_path / "s")]) == 2
    assert "--signing-state needs --signing-key" in capsys.readouterr().err


@pytest.fixture
def links() -> Iterator[list[AutopilotLink]]:
    opened: list[AutopilotLink] = []
    try:
        yield opened
    finally:
        for link in opened:
            link.close()


def test_signed_pymavlink_link_arms_and_flies_and_an_unsigned_one_cannot(key_file: Path,
                                                                        links: list[AutopilotLink]) -> None:
    from sitl_bridge.mavlink.signing import read_key_file

    port = free_udp_port()
    with running_sitl([port], speed=4.0, signing_key=read_key_file(key_file),
                      signing_state_path=key_file.with_name("sitl.state"), ready_after_s=0.2) as server:
        unsigned = open_link("pymavlink", f"udpin://127.0.0.1:{port}", connect_timeout_s=10.0)
        links.append(unsigned)
        unsigned.wait_healthy(20.0)  # it hears the signed vehicle (it checks nothing) ...
        with pytest.raises(LinkError):
            unsigned.arm(timeout_s=2.0)  # ... but its commands are refused
        assert server.rejects()["unsigned"] >= 3 and not armed(server)
        unsigned.close()

        link = open_link("pymavlink", f"udpin://127.0.0.1:{port}", connect_timeout_s=10.0,
                         signing_key_file=key_file, system_id=1)
        links.append(link)
        link.wait_healthy(20.0)
        link.arm()
        link.takeoff(5.0)
        assert link.telemetry().armed and wire_mode(server.fleet.autopilots[0]) == PX4_HOLD
        link.start_offboard((0.0, 0.0, 0.0))
        start = link.telemetry().position_ned_m
        link.set_velocity_ned(2.0, 0.0, 0.0)
        wait_until(lambda: link.telemetry().position_ned_m[0] - start[0] >= 5.0, 20.0, "5 m flown north")
        assert link.telemetry().flight_mode == "OFFBOARD"
        assert not math.isnan(link.telemetry().position_ned_m[0])
        refused = {k: v for k, v in link.rejects.items() if v}  # type: ignore[attr-defined]
        assert refused == {}, f"the signed link refused vehicle frames: {refused}"
        state = key_file.with_name(f"swarm.key.link-udpin---127.0.0.1-{port}.state")
        assert state.is_file() and stat.S_IMODE(state.stat().st_mode) == 0o600
        assert server.rejects()["bad_signature"] == 0 and server.rejects()["replay"] == 0
