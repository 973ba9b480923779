"""The agent's autopilot link: one interface (:class:`AutopilotLink`), two backends.

- :mod:`~sitl_bridge.links.mavsdk_link`: MAVSDK 4.x native core, the default (PX4).
- :mod:`~sitl_bridge.links.pymavlink_link`: pymavlink, for ArduPilot GUIDED and MAVLink 2 signing.

Open one with :func:`open_link`; connection URLs are described in :mod:`~sitl_bridge.mavlink.urls`,
signing key files in :mod:`~sitl_bridge.mavlink.signing`. Backends are imported lazily, so
importing this package loads neither MAVSDK nor pymavlink.
"""

from sitl_bridge.links.base import (
    HEARTBEAT_TIMEOUT_S,
    SETPOINT_RATE_HZ,
    AutopilotLink,
    CommandRejectedError,
    LinkConfigError,
    LinkError,
    VehicleTelemetry,
)
from sitl_bridge.links.factory import BACKENDS, DEFAULT_BACKEND, make_link, open_link
from sitl_bridge.links.sequences import ensure_airborne
from sitl_bridge.mavlink.urls import LinkUrl, LinkUrlError, default_url, parse_link_url

__all__ = [
    "BACKENDS",
    "DEFAULT_BACKEND",
    "HEARTBEAT_TIMEOUT_S",
    "SETPOINT_RATE_HZ",
    "AutopilotLink",
    "CommandRejectedError",
    "LinkConfigError",
    "LinkError",
    "LinkUrl",
    "LinkUrlError",
    "VehicleTelemetry",
    "default_url",
    "ensure_airborne",
    "make_link",
    "open_link",
    "parse_link_url",
]
