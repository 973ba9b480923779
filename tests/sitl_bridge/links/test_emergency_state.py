"""Both link backends keep the vehicle's HEARTBEAT ``system_status``: a vehicle whose planned
failure comes (the simulated autopilot in a thread, real MAVLink on loopback) reads STANDBY,
then MAV_STATE_EMERGENCY, through MAVSDK and through pymavlink alike."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.links import open_link
from sitl_bridge.links.base import MAV_STATE_EMERGENCY
from sitl_bridge.links.mavsdk_link import heartbeat_system_status
from sitl_bridge.sitl.failures import PlannedFailure
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import running_sitl
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network


def test_the_mavlink_constant_is_mavlinks() -> None:
    assert MAV_STATE_EMERGENCY == mavlink.MAV_STATE_EMERGENCY


@pytest.mark.parametrize("backend", ["mavsdk", "pymavlink"])
def test_a_link_reads_standby_then_emergency_when_the_vehicle_fails(backend: str) -> None:
    port = free_udp_port()
    with running_sitl([port], speed=4.0, failures=(PlannedFailure(0, 40, 20.0),)) as server:
        link = open_link(backend, f"udpin://127.0.0.1:{port}")  # connected: first HEARTBEAT heard
        try:
            wait_until(lambda: link.telemetry().system_status == mavlink.MAV_STATE_STANDBY, 20, "a STANDBY heartbeat")
            assert not link.telemetry().in_emergency and not server.fleet.failed[0]
            wait_until(lambda: link.telemetry().in_emergency, 20, "an EMERGENCY heartbeat")
            assert server.fleet.failed[0] and link.telemetry().system_status == MAV_STATE_EMERGENCY
        finally:
            link.close()


def test_mavsdk_heartbeat_fields_are_read_with_care() -> None:
    assert heartbeat_system_status('{"type": 2, "system_status": 6}') == 6
    for text in ("", "not json", "[]", '{"system_status": "6"}', '{"system_status": true}', '{"type": 2}'):
        assert heartbeat_system_status(text) is None, text
