"""The agent's autopilot link: one small interface, two implementations (MAVSDK, pymavlink).

Frames and units: positions are local NED metres around the vehicle's own local origin
(where its estimator started; the agent maps them into the scenario's frame with
:class:`sitl_bridge.agent.hil.ScenarioFrame`), velocities NED m/s, yaw degrees
clockwise from north, global position WGS84 degrees and metres AMSL. Times are seconds on
the link's injectable monotonic clock.

Flight mode names are MAVSDK's ``FlightMode`` names for PX4 (``READY``, ``TAKEOFF``,
``HOLD``, ``MISSION``, ``RETURN_TO_LAUNCH``, ``LAND``, ``OFFBOARD``, ``POSCTL``, ...) and the
ArduCopter mode names for ArduPilot (``GUIDED``, ``LOITER``, ``RTL``, ``LAND``, ``BRAKE``, ...).
Landed states are ``UNKNOWN``, ``ON_GROUND``, ``IN_AIR``, ``TAKING_OFF``, ``LANDING``.

Link loss: a link is alive while a HEARTBEAT from the vehicle is less than
:data:`HEARTBEAT_TIMEOUT_S` old (2.8 s, inside MAVLink's usual 3 s); :meth:`AutopilotLink.link_alive` polls it
and :meth:`AutopilotLink.on_link_change` registers a callback run on every change.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

#: A vehicle is lost after this long without a HEARTBEAT: more than two 1 Hz heartbeat periods
#: (one lost heartbeat never trips it), and with the monitor's 0.1 s poll a loss is reported
#: within 3 s of the last heartbeat (the agents' requirement; MAVSDK itself uses 3 s).
HEARTBEAT_TIMEOUT_S = 2.8
#: Minimum setpoint stream rate PX4 needs is 2 Hz; the links stream at this rate.
SETPOINT_RATE_HZ = 20.0

#: HEARTBEAT ``system_status`` (MAVLink MAV_STATE) of a vehicle that "lost control over parts or
#: over the whole airframe; in mayday and going down": how a failed vehicle says it is lost
#: (:mod:`sitl_bridge.autopilot.vehicle_failure`).
MAV_STATE_EMERGENCY = 6

LANDED_STATES = ("UNKNOWN", "ON_GROUND", "IN_AIR", "TAKING_OFF", "LANDING")
AIRBORNE_STATES = frozenset({"IN_AIR", "TAKING_OFF", "LANDING"})

Clock = Callable[[], float]
LinkCallback = Callable[[bool], None]


class LinkError(OSError):
    """The autopilot link failed: no vehicle, a command refused or timed out, the link lost.

    An ``OSError`` so that the command line reports it as one clear line.
    """


class LinkConfigError(LinkError, ValueError):
    """A link asked for something it cannot do (bad URL, signing with MAVSDK, bad key file)."""


class CommandRejectedError(LinkError):
    """The vehicle answered a command with something other than ACCEPTED."""


@dataclass(frozen=True)
class VehicleTelemetry:
    """A snapshot of the latest values received from the vehicle.

    ``position_ned_m`` (3,) local NED metres and ``velocity_ned_m_s`` (3,) NED m/s are NaN
    until the first position message; ``lat_deg``/``lon_deg``/``alt_amsl_m`` likewise;
    ``relative_alt_m`` is metres above home. ``last_update_s`` is the link clock's time of
    the latest message of any kind, ``last_heartbeat_s`` of the latest HEARTBEAT (``-inf``
    before any). ``system_status`` is the latest HEARTBEAT's MAV_STATE (0, UNINIT, before any).
    """

    position_ned_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    velocity_ned_m_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_amsl_m: float = math.nan
    relative_alt_m: float = math.nan
    yaw_deg: float = math.nan
    flight_mode: str = "UNKNOWN"
    armed: bool = False
    landed_state: str = "UNKNOWN"
    autopilot: str = "unknown"
    system_id: int = 0
    system_status: int = 0
    last_update_s: float = -math.inf
    last_heartbeat_s: float = -math.inf
    link_alive: bool = False

    @property
    def in_air(self) -> bool:
        """True while the landed state says the vehicle is off the ground."""
        return self.landed_state in AIRBORNE_STATES

    @property
    def in_emergency(self) -> bool:
        """True while the vehicle's HEARTBEAT says MAV_STATE_EMERGENCY (it is lost)."""
        return self.system_status == MAV_STATE_EMERGENCY

    @property
    def has_position(self) -> bool:
        return bool(np.all(np.isfinite(self.position_ned_m)))


class AutopilotLink(abc.ABC):
    """Connection to one vehicle's autopilot. Blocking calls, safe to use from one thread;
    telemetry is kept up to date by the backend's own threads.

    Typical use::

        link.connect(timeout_s=30); link.wait_healthy(timeout_s=30)
        ensure_airborne(link, altitude_m=20.0)          # never re-arms a flying vehicle
        link.start_offboard((0.0, 0.0, 0.0))
        while flying: link.set_velocity_ned(vn, ve, vd)  # >= 10 Hz
        link.hold(); link.land(); link.close()
    """

    backend: str = "abstract"

    # --- connection -------------------------------------------------------------------
    @abc.abstractmethod
    def connect(self, timeout_s: float = 30.0) -> None:
        """Open the connection and wait for the vehicle's first HEARTBEAT (LinkError on timeout)."""

    @abc.abstractmethod
    def wait_healthy(self, timeout_s: float = 30.0) -> None:
        """Wait until local and global position and home are valid, the landed state is known
        and the vehicle is armable or already armed (LinkError on timeout, naming what is missing)."""

    @abc.abstractmethod
    def telemetry(self) -> VehicleTelemetry:
        """The latest received values (a consistent snapshot)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop streaming, stop threads and release the connection. Idempotent."""

    # --- actions ----------------------------------------------------------------------
    @abc.abstractmethod
    def arm(self, timeout_s: float = 10.0) -> None:
        """Arm, and wait until the HEARTBEAT says armed."""

    @abc.abstractmethod
    def takeoff(self, altitude_m: float, timeout_s: float = 60.0, *, wait: bool = True) -> None:
        """Climb to ``altitude_m`` above home and wait until within tolerance of it
        (:func:`takeoff_done`); ``wait=False`` returns once the command is accepted (the agent's
        guarded take-off watches the climb itself, :mod:`sitl_bridge.agent.takeoff_guard`)."""

    @abc.abstractmethod
    def start_offboard(self, initial_velocity_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
                       yaw_deg: float | None = None, timeout_s: float = 10.0) -> None:
        """Stream ``initial_velocity_ned_m_s`` first, then switch to OFFBOARD (GUIDED on
        ArduPilot) and wait until the HEARTBEAT reports it."""

    @abc.abstractmethod
    def set_velocity_ned(self, v_north_m_s: float, v_east_m_s: float, v_down_m_s: float,
                         yaw_deg: float | None = None) -> None:
        """Replace the streamed setpoint (re-sent at :data:`SETPOINT_RATE_HZ` until changed).
        ``yaw_deg`` None keeps the current heading."""

    @abc.abstractmethod
    def offboard_active(self) -> bool:
        """True while the vehicle is in OFFBOARD (GUIDED) and setpoints are streamed."""

    @abc.abstractmethod
    def hold(self, timeout_s: float = 10.0) -> None:
        """Stop streaming and hover in place (PX4 Hold, ArduCopter LOITER); wait for the mode."""

    @abc.abstractmethod
    def land(self, timeout_s: float | None = None) -> None:
        """Stop streaming and land here. With ``timeout_s``, wait until on the ground."""

    @abc.abstractmethod
    def return_to_launch(self) -> None:
        """Stop streaming and return to launch (PX4 RTL, ArduCopter RTL)."""

    # --- link health ------------------------------------------------------------------
    @abc.abstractmethod
    def link_alive(self) -> bool:
        """True while the vehicle's latest HEARTBEAT is less than 3 s old."""

    @abc.abstractmethod
    def on_link_change(self, callback: LinkCallback) -> None:
        """Call ``callback(alive)`` from the link's monitor thread on every change of
        :meth:`link_alive` (lost after HEARTBEAT_TIMEOUT_S without HEARTBEAT, and back)."""

    # --- helpers shared by both backends ----------------------------------------------
    def is_airborne(self) -> bool:
        """Armed and off the ground. Raises LinkError while the landed state is unknown,
        because guessing "on the ground" could re-arm a flying vehicle."""
        snapshot = self.telemetry()
        if snapshot.landed_state == "UNKNOWN":
            raise LinkError(f"{self.backend} link: the vehicle's landed state is unknown "
                            "(no EXTENDED_SYS_STATE yet); cannot tell whether it is airborne")
        return snapshot.armed and snapshot.in_air

    def __enter__(self) -> AutopilotLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def validate_velocity(values: Sequence[float]) -> tuple[float, float, float]:
    """Three finite floats (NED m/s), or LinkConfigError naming the bad component."""
    if len(values) != 3:
        raise LinkConfigError(f"a NED velocity has 3 components, got {len(values)}")
    out = tuple(float(v) for v in values)
    for name, value in zip(("north", "east", "down"), out, strict=True):
        if not math.isfinite(value):
            raise LinkConfigError(f"velocity {name} component is {value}; it must be finite")
    return out  # type: ignore[return-value]


def takeoff_tolerance_m(altitude_m: float) -> float:
    """How close to the takeoff altitude counts as reached: 5%, at least 0.5 m."""
    return max(0.5, 0.05 * altitude_m)


def height_above_home_m(t: VehicleTelemetry) -> float:
    """Metres above home: the relative altitude if known, else minus local down, else -inf."""
    if math.isfinite(t.relative_alt_m):
        return t.relative_alt_m
    down = float(t.position_ned_m[2])
    return -down if math.isfinite(down) else -math.inf


def takeoff_done(t: VehicleTelemetry, altitude_m: float) -> bool:
    """Within :func:`takeoff_tolerance_m` of ``altitude_m`` and past the takeoff phase."""
    return (height_above_home_m(t) >= altitude_m - takeoff_tolerance_m(altitude_m)
            and t.landed_state == "IN_AIR")
