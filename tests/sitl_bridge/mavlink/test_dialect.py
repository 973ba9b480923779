"""Mode numbers of the pymavlink backend's PX4 and ArduCopter personalities."""

from __future__ import annotations

import pytest

from sitl_bridge.mavlink.dialect import ARDUCOPTER, PX4, personality_for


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
    assert ARDUCOPTER.mode_name(number) == name
    assert ARDUCOPTER.set_mode_params(name, armed=True) == (1.0, float(number), 0.0)


def test_arducopter_roles_and_unknown_modes() -> None:
    assert (ARDUCOPTER.offboard_mode, ARDUCOPTER.hold_mode, ARDUCOPTER.rtl_mode) == ("GUIDED", "LOITER", "RTL")
    assert ARDUCOPTER.mode_name(250) == "UNKNOWN(250)"


def test_personality_from_heartbeat_autopilot_field() -> None:
    assert personality_for(12) is PX4
    assert personality_for(3) is ARDUCOPTER
    assert personality_for(8) is None  # MAV_AUTOPILOT_INVALID: a ground station, not a vehicle
    assert personality_for(0) is None
