"""Versioned, validated wire messages of the swarm bus (zenoh payloads).

Encoding: one UTF-8 JSON object per sample, so a radar driver or viewer in any language can
publish or read them. Every object starts with ``"schema": "<name>/<version>"``; this build
reads and writes version 1 of:

``swarmsearch.radar/1`` on ``swarmsearch/<id>/uav/<i>/radar``::

    {"schema": "swarmsearch.radar/1", "stamp_s": 1717171717.25, "uav": 0, "frame": "local_ned",
     "detections": [{"kind": "obstacle", "pos_ned_m": [70.0, 60.0, -25.0], "pos_sigma_m": 0.5,
                     "vel_ned_m_s": [0.0, 2.0, 0.0], "vel_sigma_m_s": 0.4, "radius_m": 5.0,
                     "sensor_id": 7}]}

``swarmsearch.team/2`` on ``swarmsearch/<id>/uav/<i>/team`` (one per decision step of the
sender)::

    {"schema": "swarmsearch.team/2", "uav": 2, "seq": 41, "stamp_s": 1717171717.5,
     "frame": "local_ned", "pos_ned_m": [10.0, 80.0, -20.0], "vel_ned_m_s": [4.0, 0.0, 0.0],
     "status": "searching", "mission_complete": false,
     "targets_found": [{"pos_ned_m": [130.0, 20.0, -15.0], "id": "target-1"}],
     "explored": [[8, 13, 2, 1], [8, 14, 2, 2]],
     "explored_map": {"shape": [14, 14, 3], "bits": "AAAA...AAA="}}

Version 2 added ``explored_map`` (optional, left out of most messages): the sender's whole
team map as a bitset of the visit grid (:mod:`sitl_bridge.bus.visit_map`), sent when it
hears a peer anew (a new peer, or one back after it was lost or went silent) and every
``--map-digest-steps`` messages (:class:`sitl_bridge.agent.team.TeamKnowledge`). A version 1
message is refused (``schema``), as any other version: every agent of a swarm runs one build.

``swarmsearch.world/1`` on ``swarmsearch/<id>/world`` (ground truth, for viewers and tests)::

    {"schema": "swarmsearch.world/1", "stamp_s": ..., "frame": "local_ned",
     "vehicles": [{"uav": 0, "pos_ned_m": [...], "vel_ned_m_s": [...]}],
     "obstacles": [{"pos_ned_m": [...], "vel_ned_m_s": [...], "radius_m": 5.0}],
     "targets": [{"pos_ned_m": [...], "found": false}]}

Frames and units: every position is local NED in metres (``frame`` is always
``"local_ned"``) around the vehicles' common home, the scenario's world origin; velocities
are NED metres per second; sigmas are 1-sigma standard deviations per axis in metres
(m/s for velocity). A world point p (x east, y north, z up, world units) is
``(p_y * mpu, p_x * mpu, -p_z * mpu)`` in NED metres. ``explored`` entries are
``[ix, iy, iz, count]``: indices in the scenario's visit grid (world axes x, y, z; cell edge
``space.cell_size``) and how many new visits the sender made there since its last message.
``explored_map`` is ``{"shape": [gx, gy, gz], "bits": base64}``: ``shape`` the visit grid
(``space.grid_shape``, checked against the receiver's), ``bits`` ceil(gx*gy*gz / 8) bytes, cell
(ix, iy, iz) at bit k = (ix*gy + iy)*gz + iz, most significant bit of each byte first, 1 =
explored (visited at least once; counts do not travel in it).

Time: ``stamp_s`` is seconds on the swarm's shared time base, by default UNIX time
(``time.time()``, kept in step across machines by NTP/PTP or a GPS clock) read when the data
was measured (radar) or the message built (team, world). A simulator that runs faster than
real time publishes its simulated clock instead and gives the agents the same clock. The
receiver checks freshness against its own ``now_s`` (see :class:`MessageLimits`).

Optional fields (``vel_ned_m_s``, ``vel_sigma_m_s``, ``radius_m``, ``sensor_id``, target
``id``, ``explored_map``) may be left out or null. Unknown fields, missing fields, wrong types, NaN or infinite
numbers and values out of range are refused: ``decode_*`` raise :class:`MessageError` naming
the field, with a ``reason`` the bus counts drops by.

Each message below is declared once (:mod:`sitl_bridge.bus.schema`): its fields with their
kind, range, unit and optionality, its schema string and its topic. Encoding, decoding and
validation come from that declaration. To add a message: declare it here (a frozen
dataclass under ``@wire_message``, its nested entries under ``@wire_struct``) and give its
topic a row in :data:`sitl_bridge.bus.topics.TOPICS`.
"""

# wire_field returns a dataclasses.Field (as dataclasses.field does), not a shared default value:
# ruff: noqa: RUF009
from __future__ import annotations

from dataclasses import dataclass

from sitl_bridge.bus.schema import (
    Boolean,
    Choice,
    Constant,
    ExploredMap,
    Identifier,
    Integer,
    Items,
    Number,
    Vector3,
    VisitCells,
    WireObject,
    decode_message,
    encode,
    layout_of,
    wire_field,
    wire_message,
    wire_struct,
)
from sitl_bridge.bus.topics import liveliness_key, radar_key, team_key, validate_swarm_id, world_key
from sitl_bridge.bus.visit_map import VisitMap
from sitl_bridge.bus.wire import DEFAULT_LIMITS, MessageError, MessageLimits

FRAME = "local_ned"
DETECTION_KINDS = ("obstacle", "target")
#: starting: arming / taking off; searching: flying the policy; holding: paused in place
#: (e.g. waiting for peers); done: all targets found, holding; landing; failsafe: link or
#: safety failure, not commanding.
TEAM_STATUSES = ("starting", "searching", "holding", "done", "landing", "failsafe")

Vec3 = tuple[float, float, float]
SensorId = int | str | None

# Field kinds shared by the messages (ranges name MessageLimits attributes).
_STAMP = Number(0.0, 1.0e12)
_POSITION = Vector3("max_abs_pos_m")
_VELOCITY = Vector3("max_speed_m_s")
_UAV = Integer(0, "max_uav_index")


def _frame() -> str:
    return wire_field(Constant(FRAME), doc="frame of every position and velocity")


def _stamp() -> float:
    return wire_field(_STAMP, unit="s", doc="swarm time base (UNIX time by default)")


@wire_struct
@dataclass(frozen=True)
class RadarDetection(WireObject):
    """One radar return. kind: obstacle | target. pos_ned_m: (3,) local NED metres.
    pos_sigma_m: 1-sigma position noise per axis. vel_ned_m_s / vel_sigma_m_s: measured
    velocity and its noise, if the sensor gives one. radius_m: the object's size if known.
    sensor_id: the sensor's own track id if it has one (the tracker associates either way)."""

    kind: str = wire_field(Choice(DETECTION_KINDS))
    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    pos_sigma_m: float = wire_field(Number(0.0, "max_sigma_m", lo_open=True), unit="m")
    vel_ned_m_s: Vec3 | None = wire_field(_VELOCITY, unit="m/s", optional=True)
    vel_sigma_m_s: float | None = wire_field(Number(0.0, "max_sigma_m", lo_open=True), unit="m/s", optional=True)
    radius_m: float | None = wire_field(Number(0.0, "max_abs_pos_m"), unit="m", optional=True)
    sensor_id: SensorId = wire_field(Identifier(), optional=True)


@wire_message("swarmsearch.radar/1", topic="radar")
@dataclass(frozen=True)
class RadarMessage(WireObject):
    """The detections of one radar scan of UAV ``uav`` measured at ``stamp_s``."""

    stamp_s: float = _stamp()
    uav: int = wire_field(_UAV)
    frame: str = _frame()
    detections: tuple[RadarDetection, ...] = wire_field(Items(RadarDetection), default=())


@wire_struct
@dataclass(frozen=True)
class TargetReport(WireObject):
    """A found target: pos_ned_m (3,) local NED metres; id if the finder has one."""

    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    id: SensorId = wire_field(Identifier(), optional=True, none_as_null=True)


@wire_message("swarmsearch.team/2", topic="team")
@dataclass(frozen=True)
class TeamMessage(WireObject):
    """What UAV ``uav`` tells its team. seq increases by one per message from one process
    (it restarts at 0 when the process restarts). explored: (ix, iy, iz, count) new visits
    in the scenario's visit grid since the sender's previous message. explored_map: when
    given, every cell the sender's team map holds explored (:class:`VisitMap`, its own and
    what it heard), so a receiver repairs the deltas it missed."""

    uav: int = wire_field(_UAV)
    seq: int = wire_field(Integer(0, "max_seq"))
    stamp_s: float = _stamp()
    frame: str = _frame()
    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    vel_ned_m_s: Vec3 = wire_field(_VELOCITY, unit="m/s")
    status: str = wire_field(Choice(TEAM_STATUSES))
    mission_complete: bool = wire_field(Boolean(), default=False)
    targets_found: tuple[TargetReport, ...] = wire_field(Items(TargetReport), default=())
    explored: tuple[tuple[int, int, int, int], ...] = wire_field(VisitCells(), default=())
    explored_map: VisitMap | None = wire_field(ExploredMap(), optional=True,
                                               doc="the sender's whole team map (bitset), now and then")


@wire_struct
@dataclass(frozen=True)
class VehicleTruth(WireObject):
    """Where UAV ``uav`` truly is (local NED metres) and how fast it flies (m/s)."""

    uav: int = wire_field(_UAV)
    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    vel_ned_m_s: Vec3 = wire_field(_VELOCITY, unit="m/s")


@wire_struct
@dataclass(frozen=True)
class ObstacleTruth(WireObject):
    """An obstacle's true centre (local NED m), velocity (m/s) and radius (m)."""

    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    vel_ned_m_s: Vec3 = wire_field(_VELOCITY, unit="m/s")
    radius_m: float = wire_field(Number(0.0, "max_abs_pos_m"), unit="m")


@wire_struct
@dataclass(frozen=True)
class TargetTruth(WireObject):
    """A target's true position (local NED m) and whether the team has found it."""

    pos_ned_m: Vec3 = wire_field(_POSITION, unit="m")
    found: bool = wire_field(Boolean())


@wire_message("swarmsearch.world/1", topic="world")
@dataclass(frozen=True)
class WorldMessage(WireObject):
    """Ground truth of the simulated world at ``stamp_s`` (local NED metres)."""

    stamp_s: float = _stamp()
    frame: str = _frame()
    vehicles: tuple[VehicleTruth, ...] = wire_field(Items(VehicleTruth), default=())
    obstacles: tuple[ObstacleTruth, ...] = wire_field(Items(ObstacleTruth), default=())
    targets: tuple[TargetTruth, ...] = wire_field(Items(TargetTruth), default=())


Message = RadarMessage | TeamMessage | WorldMessage
SCHEMA_RADAR = layout_of(RadarMessage).schema
SCHEMA_TEAM = layout_of(TeamMessage).schema
SCHEMA_WORLD = layout_of(WorldMessage).schema


def decode_radar(payload: bytes | str, *, now_s: float | None = None, key: str | None = None,
                 limits: MessageLimits = DEFAULT_LIMITS) -> RadarMessage:
    """Parse and validate a ``swarmsearch.radar/1`` payload.

    now_s: the receiver's clock on the messages' time base; None skips the freshness check.
    key: the key the sample arrived on; if given, it must be a radar key of the same UAV.
    Raises MessageError.
    """
    return decode_message(RadarMessage, payload, now_s=now_s, key=key, limits=limits)


def decode_team(payload: bytes | str, *, now_s: float | None = None, key: str | None = None,
                limits: MessageLimits = DEFAULT_LIMITS) -> TeamMessage:
    """Parse and validate a ``swarmsearch.team/2`` payload (see :func:`decode_radar` for
    ``now_s`` and ``key``; the key's UAV index must equal the ``uav`` field, else the
    MessageError's reason is ``spoofed``)."""
    return decode_message(TeamMessage, payload, now_s=now_s, key=key, limits=limits)


def decode_world(payload: bytes | str, *, now_s: float | None = None,
                 limits: MessageLimits = DEFAULT_LIMITS) -> WorldMessage:
    """Parse and validate a ``swarmsearch.world/1`` payload."""
    return decode_message(WorldMessage, payload, now_s=now_s, limits=limits)


# Re-exported so callers need one import for the message layer.
__all__ = [
    "DEFAULT_LIMITS", "DETECTION_KINDS", "FRAME", "SCHEMA_RADAR", "SCHEMA_TEAM", "SCHEMA_WORLD", "TEAM_STATUSES",
    "Message", "MessageError", "MessageLimits", "ObstacleTruth", "RadarDetection", "RadarMessage", "SensorId",
    "TargetReport", "TargetTruth", "TeamMessage", "Vec3", "VehicleTruth", "VisitMap", "WorldMessage", "decode_message",
    "decode_radar", "decode_team", "decode_world", "encode", "liveliness_key", "radar_key", "team_key",
    "validate_swarm_id", "world_key",
]
