"""The real MAVSDK 4.x client (native core through ctypes) flies the simulated autopilot
over loopback UDP: connect, health, arm, takeoff, offboard velocity, hold, land, disarm;
and several vehicles at once on their own ports."""

import math

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from tests.harness.ports import free_udp_port  # noqa: E402
from tests.harness.sitl_harness import running_sitl  # noqa: E402
from tests.harness.waiting import wait_until  # noqa: E402

pytestmark = pytest.mark.network
SPEED = 4.0


class Drone:
    """One MAVSDK instance listening with udpin on its own port."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        assert self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
        self.system = None

    def connect(self) -> None:
        self.system = self.mavsdk.first_autopilot(15.0)
        assert self.system is not None, "no autopilot discovered"
        self.telemetry, self.action, self.offboard = Telemetry(self.system), Action(self.system), Offboard(self.system)

    def close(self) -> None:
        self.mavsdk.destroy()


@pytest.fixture
def drones(request):
    made = []

    def make(n: int) -> list[Drone]:
        for _ in range(n):
            made.append(Drone(free_udp_port()))
        return made

    try:
        yield make
    finally:
        for drone in made:
            drone.close()


def test_mavsdk_full_flight(drones):
    (drone,) = drones(1)
    with running_sitl([drone.port], speed=SPEED) as server:
        drone.connect()
        tel, action, offboard = drone.telemetry, drone.action, drone.offboard
        wait_until(tel.health_all_ok, 10, "health_all_ok")
        assert tel.health().is_armable
        assert not tel.armed() and not tel.in_air()
        action.set_takeoff_altitude(4.0)
        assert action.get_takeoff_altitude() == pytest.approx(4.0)
        action.arm()
        wait_until(tel.armed, 5, "armed telemetry")
        action.takeoff()
        wait_until(lambda: tel.flight_mode() == FlightMode.TAKEOFF, 5, "TAKEOFF mode")
        wait_until(tel.in_air, 10, "in air")
        wait_until(lambda: tel.flight_mode() == FlightMode.HOLD, 20, "HOLD after takeoff")
        assert tel.position().relative_altitude_m == pytest.approx(4.0, abs=0.35)

        start = tel.position_velocity_ned().position
        offboard.set_velocity_ned(VelocityNedYaw(2.0, 1.0, 0.0, 0.0))
        offboard.start()  # at once after the first setpoint, as MAVSDK's examples do
        t0 = server.sim_time_s
        wait_until(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "OFFBOARD")
        assert offboard.is_active()
        wait_until(lambda: server.sim_time_s - t0 >= 5.0, 10, "5 simulated seconds")
        offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        flown_s = server.sim_time_s - t0
        wait_until(lambda: math.hypot(tel.velocity_ned().north_m_s, tel.velocity_ned().east_m_s) < 0.02
                 and server.sim_time_s - t0 > flown_s + 2.0, 10, "stopped")
        end = tel.position_velocity_ned().position
        assert end.north_m - start.north_m == pytest.approx(2.0 * flown_s, rel=0.10)
        assert end.east_m - start.east_m == pytest.approx(1.0 * flown_s, rel=0.10)
        assert tel.flight_mode() == FlightMode.OFFBOARD and tel.in_air() and tel.armed()

        action.hold()
        wait_until(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "HOLD")
        action.land()
        wait_until(lambda: tel.flight_mode() == FlightMode.LAND, 5, "LAND")
        wait_until(lambda: not tel.in_air(), 30, "landed")
        action.disarm()  # before the 2 s auto-disarm, or after it: accepted either way
        wait_until(lambda: not tel.armed(), 5, "disarmed")
        assert server.rejects().total() == 0


def test_several_vehicles_on_their_own_ports(drones):
    fleet = drones(3)
    with running_sitl([d.port for d in fleet], speed=SPEED):
        for d in fleet:
            d.connect()
        for d in fleet:
            wait_until(d.telemetry.health_all_ok, 10, "health_all_ok")
        fleet[1].action.arm()
        wait_until(fleet[1].telemetry.armed, 5, "vehicle 2 armed")
        fleet[1].action.takeoff()
        wait_until(fleet[1].telemetry.in_air, 10, "vehicle 2 in air")
        # only vehicle 2 flies; each client sees its own vehicle
        assert not fleet[0].telemetry.armed() and not fleet[2].telemetry.armed()
        assert not fleet[0].telemetry.in_air()
        homes = [d.telemetry.home() for d in fleet]
        assert len({(round(h.latitude_deg, 7), round(h.longitude_deg, 7)) for h in homes}) == 3
