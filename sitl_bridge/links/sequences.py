"""Flight sequences built on :class:`~sitl_bridge.links.base.AutopilotLink`."""

from __future__ import annotations

import logging

from sitl_bridge.links.base import AutopilotLink

log = logging.getLogger(__name__)

#: Seconds an autopilot may take to arm.
ARM_TIMEOUT_S = 10.0


def already_airborne(link: AutopilotLink) -> bool:
    """Whether the vehicle is armed and in the air already (an agent restarted mid-mission), said
    in the log: such a vehicle is never re-armed or taken off again. Raises LinkError (from
    :meth:`~AutopilotLink.is_airborne`) while the landed state is unknown."""
    if not link.is_airborne():
        return False
    snapshot = link.telemetry()
    log.info("vehicle already airborne (mode %s, %.1f m up): not arming or taking off",
             snapshot.flight_mode, -float(snapshot.position_ned_m[2]))
    return True


def ensure_airborne(link: AutopilotLink, altitude_m: float, *, arm_timeout_s: float = ARM_TIMEOUT_S,
                    takeoff_timeout_s: float = 60.0) -> bool:
    """Get the vehicle into the air at ``altitude_m`` metres above home, unless it already is.

    A vehicle found armed and in the air (an agent restarted mid-mission) is never re-armed
    or taken off again: returns False and leaves it as it is. Otherwise arms (if needed),
    takes off, waits for the altitude and returns True. Raises LinkError (from
    :meth:`~AutopilotLink.is_airborne`) while the landed state is unknown, rather than guess.
    """
    if already_airborne(link):
        return False
    link.arm(arm_timeout_s)
    link.takeoff(altitude_m, takeoff_timeout_s)
    return True
