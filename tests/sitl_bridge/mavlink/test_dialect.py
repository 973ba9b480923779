"""The dialect tables: PX4 and ArduCopter modes on the wire, roles, parameters, look-ups."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_bridge.mavlink.dialects import (
    ARDUPILOT,
    DIALECTS,
    PX4,
    AltitudeReference,
    Dialect,
    ModeRole,
    ParamRole,
    dialect_for,
    dialect_named,
)
from tests.harness.sitl_harness import PX4_HOLD, PX4_LAND, PX4_OFFBOARD, PX4_RTL, PX4_TAKEOFF

ALL_MODES = [(dialect, name) for dialect in DIALECTS.values() for name in dialect.modes]


@pytest.mark.parametrize(("custom_mode", "name"), [
    (196608, "POSCTL"), (393216, "OFFBOARD"), (33816576, "TAKEOFF"), (50593792, "HOLD"),
    (84148224, "RETURN_TO_LAUNCH"), (100925440, "LAND"), ((4 << 16) | (1 << 24), "READY"),
    ((4 << 16) | (4 << 24), "MISSION"), (1 << 16, "MANUAL"), (99 << 16, "UNKNOWN(6488064)"),
])
def test_px4_custom_modes_decode_to_mavsdk_names(custom_mode: int, name: str) -> None:
    assert PX4.mode_name(custom_mode) == name


@pytest.mark.parametrize(("mode", "armed", "params"), [
    ("OFFBOARD", False, (1.0, 6.0, 0.0)),
    ("HOLD", True, (129.0, 4.0, 3.0)),
    ("RETURN_TO_LAUNCH", True, (129.0, 4.0, 5.0)),
    ("LAND", False, (1.0, 4.0, 6.0)),
])
def test_px4_do_set_mode_params(mode: str, armed: bool, params: tuple[float, float, float]) -> None:
    assert PX4.set_mode_params(mode, armed) == params
    main, sub = int(params[1]), int(params[2])
    assert PX4.mode_name((main << 16) | (sub << 24)) == mode  # what the heartbeat will then say


@pytest.mark.parametrize(("number", "name"), [(4, "GUIDED"), (5, "LOITER"), (6, "RTL"), (9, "LAND"), (17, "BRAKE")])
def test_arducopter_modes_round_trip(number: int, name: str) -> None:
    assert ARDUPILOT.mode_name(number) == name
    assert ARDUPILOT.set_mode_params(name, armed=True) == (1.0, float(number), 0.0)


def test_arducopter_roles_and_unknown_modes() -> None:
    assert (ARDUPILOT.offboard_mode, ARDUPILOT.hold_mode, ARDUPILOT.rtl_mode) == ("GUIDED", "LOITER", "RTL")
    assert ARDUPILOT.mode_name(250) == "UNKNOWN(250)"


@pytest.mark.parametrize(("dialect", "name"), ALL_MODES, ids=[f"{d.name}-{n}" for d, n in ALL_MODES])
def test_every_mode_of_every_table_round_trips(dialect: Dialect, name: str) -> None:
    custom_mode = dialect.custom_mode(name)
    assert dialect.decode_mode(custom_mode) == name
    assert dialect.mode_name(custom_mode) == name
    for armed in (False, True):
        base, param2, param3 = dialect.set_mode_params(name, armed)
        assert int(base) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert dialect.mode_from_set_mode(param2, param3) == name


@pytest.mark.parametrize("dialect", list(DIALECTS.values()), ids=list(DIALECTS))
def test_numbers_outside_a_table_are_unknown(dialect: Dialect) -> None:
    used = set(dialect.modes.values())
    unused = next(n for n in range(1, 1 << 20) if dialect.codec.canonical(n << 16) not in used) << 16
    assert dialect.decode_mode(unused) is None
    assert dialect.mode_name(unused) == f"UNKNOWN({unused})"
    with pytest.raises(ValueError, match="no mode 'WARP'"):
        dialect.custom_mode("WARP")
    for param2, param3 in [(math.nan, 0.0), (math.inf, 0.0), (4.5, 0.0), (-1.0, 0.0), (2.0**32, 0.0)]:
        assert dialect.mode_from_set_mode(param2, param3) is None


def test_px4_reads_the_sub_mode_under_auto_only() -> None:
    assert PX4.decode_mode((6 << 16) | (3 << 24)) == "OFFBOARD"
    assert PX4.decode_mode((4 << 16) | (3 << 24) | 0xFFFF) == "HOLD"  # reserved low 16 bits ignored
    assert PX4.mode_from_set_mode(3.0, 7.0) == "POSCTL"
    assert PX4.mode_from_set_mode(4.0, 0.0) is None  # AUTO needs a sub mode
    assert PX4.mode_from_set_mode(4.0, 256.0) is None  # a sub mode is a uint8


def test_the_harness_px4_constants_are_the_px4_table() -> None:
    by_role = {role: PX4.custom_mode(PX4.role_mode(role)) for role in ModeRole if PX4.role_mode(role)}
    assert (by_role[ModeRole.HOLD], by_role[ModeRole.OFFBOARD], by_role[ModeRole.TAKEOFF], by_role[ModeRole.LAND],
            by_role[ModeRole.RTL]) == (PX4_HOLD, PX4_OFFBOARD, PX4_TAKEOFF, PX4_LAND, PX4_RTL)


def test_roles_name_modes_of_their_own_table() -> None:
    for dialect in DIALECTS.values():
        assert {ModeRole.OFFBOARD, ModeRole.HOLD, ModeRole.LAND, ModeRole.RTL} <= set(dialect.roles)
        for role, mode in dialect.roles.items():
            assert dialect.role_of(mode) is role
    assert ARDUPILOT.role_mode(ModeRole.TAKEOFF) is None  # ArduCopter takes off in GUIDED


def test_dialect_from_heartbeat_autopilot_field() -> None:
    assert dialect_for(mavlink.MAV_AUTOPILOT_PX4) is PX4
    assert dialect_for(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) is ARDUPILOT
    assert dialect_for(mavlink.MAV_AUTOPILOT_INVALID) is None  # a ground station, not a vehicle
    assert dialect_for(mavlink.MAV_AUTOPILOT_GENERIC) is None


def test_dialect_by_name() -> None:
    assert dialect_named("px4") is PX4
    assert dialect_named("ardupilot") is ARDUPILOT
    with pytest.raises(ValueError, match="ardupilot, px4"):
        dialect_named("betaflight")


def test_heartbeat_identity_and_command_semantics() -> None:
    assert (PX4.autopilot, PX4.vehicle_type) == (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR)
    assert ARDUPILOT.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert PX4.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert PX4.takeoff_altitude is AltitudeReference.AMSL and PX4.land_by_command and PX4.arm_in_mode is None
    assert ARDUPILOT.takeoff_altitude is AltitudeReference.HOME and not ARDUPILOT.land_by_command
    assert ARDUPILOT.arm_in_mode == "GUIDED"
    assert ARDUPILOT.stream_rates_hz[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == 50.0 and not PX4.stream_rates_hz


def test_parameter_names_and_units_differ() -> None:
    assert PX4.param(ParamRole.TAKEOFF_ALTITUDE).name == "MIS_TAKEOFF_ALT"
    takeoff = ARDUPILOT.param(ParamRole.TAKEOFF_ALTITUDE)
    assert (takeoff.name, takeoff.unit, takeoff.from_si(2.5), takeoff.to_si(250.0)) == ("PILOT_TKOFF_ALT", "cm",
                                                                                      250.0, 2.5)
    assert ARDUPILOT.param(ParamRole.RTL_ALTITUDE).to_si(1500.0) == 15.0
    assert (PX4.param(ParamRole.GEOFENCE_ACTION).name, ARDUPILOT.param(ParamRole.GEOFENCE_ACTION).name) == (
        "GF_ACTION", "FENCE_ACTION")
    assert set(PX4.params) == set(ParamRole) == set(ARDUPILOT.params)


def test_a_table_with_a_role_outside_it_is_refused() -> None:
    with pytest.raises(ValueError, match="roles missing"):
        Dialect(name="broken", autopilot=0, vehicle_type=0, codec=PX4.codec, modes={"HOLD": PX4.modes["HOLD"]},
                roles={ModeRole.HOLD: "HOLD", ModeRole.OFFBOARD: "OFFBOARD"}, params={},
                takeoff_altitude=AltitudeReference.AMSL, land_by_command=True)
