"""Flight sequences built on :class:`~sitl_bridge.links.base.AutopilotLink`."""

from __future__ import annotations

import logging

from sitl_bridge.links.base import AutopilotLink

log = logging.getLogger(__name__)


def ensure_airborne(link: AutopilotLink, altitude_m: float, *, arm_timeout_s: float = 10.0,
                    takeoff_timeout_s: float = 60.0) -> bool:
    """Get the vehicle into the air at ``altitude_m`` metres above home, unless it already is.

    A vehicle found armed and in the air (an agent restarted mid-mission) is never re-armed
    or taken off again: returns False and leaves it as it is. Otherwise arms (if needed),
    takes off, waits for the altitude and returns True. Raises LinkError (from
    :meth:`~AutopilotLink.is_airborne`) while the landed state is unknown, rather than guess.
    """
    if link.is_airborne():
        snapshot = link.telemetry()
        log.info("vehicle already airborne (mode %s, %.1f m up): not arming or taking off",
                 snapshot.flight_mode, -float(snapshot.position_ned_m[2]))
        return False
    link.arm(arm_timeout_s)
    link.takeoff(altitude_m, takeoff_timeout_s)
    return True
