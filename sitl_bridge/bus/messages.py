"""Versioned, validated wire messages of the swarm bus (zenoh payloads).

Encoding: one UTF-8 JSON object per sample, so a radar driver or viewer in any language can
publish or read them. Every object starts with ``"schema": "<name>/<version>"``; this build
reads and writes version 1 of:

``swarmsearch.radar/1`` on ``swarmsearch/<id>/uav/<i>/radar``::

    {"schema": "swarmsearch.radar/1", "stamp_s": 1717171717.25, "uav": 0, "frame": "local_ned",
     "detections": [{"kind": "obstacle", "pos_ned_m": [70.0, 60.0, -25.0], "pos_sigma_m": 0.5,
                     "vel_ned_m_s": [0.0, 2.0, 0.0], "vel_sigma_m_s": 0.4, "radius_m": 5.0,
                     "sensor_id": 7}]}

``swarmsearch.team/1`` on ``swarmsearch/<id>/uav/<i>/team``::

    {"schema": "swarmsearch.team/1", "uav": 2, "seq": 41, "stamp_s": 1717171717.5,
     "frame": "local_ned", "pos_ned_m": [10.0, 80.0, -20.0], "vel_ned_m_s": [4.0, 0.0, 0.0],
     "status": "searching", "mission_complete": false,
     "targets_found": [{"pos_ned_m": [130.0, 20.0, -15.0], "id": null}],
     "explored": [[8, 13, 2, 1], [8, 14, 2, 2]]}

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

Time: ``stamp_s`` is seconds on the swarm's shared time base, by default UNIX time
(``time.time()``, kept in step across machines by NTP/PTP or a GPS clock) read when the data
was measured (radar) or the message built (team, world). A simulator that runs faster than
real time publishes its simulated clock instead and gives the agents the same clock. The
receiver checks freshness against its own ``now_s`` (see :class:`MessageLimits`).

Optional fields (``vel_ned_m_s``, ``vel_sigma_m_s``, ``radius_m``, ``sensor_id``, target
``id``) may be left out or null. Unknown fields, missing fields, wrong types, NaN or infinite
numbers and values out of range are refused: ``decode_*`` raise :class:`MessageError` naming
the field, with a ``reason`` the bus counts drops by.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sitl_bridge.bus.topics import (
    SwarmKeyError,
    liveliness_key,
    parse_uav_key,
    radar_key,
    team_key,
    validate_swarm_id,
    world_key,
)
from sitl_bridge.bus.wire import DEFAULT_LIMITS, Fields, MessageError, MessageLimits, dumps, parse_json_object

SCHEMA_RADAR = "swarmsearch.radar/1"
SCHEMA_TEAM = "swarmsearch.team/1"
SCHEMA_WORLD = "swarmsearch.world/1"
FRAME = "local_ned"
DETECTION_KINDS = ("obstacle", "target")
#: starting: arming / taking off; searching: flying the policy; holding: paused in place
#: (e.g. waiting for peers); done: all targets found, holding; landing; failsafe: link or
#: safety failure, not commanding.
TEAM_STATUSES = ("starting", "searching", "holding", "done", "landing", "failsafe")
_MAX_COUNT = 2**31 - 1

Vec3 = tuple[float, float, float]
SensorId = int | str | None


@dataclass(frozen=True)
class RadarDetection:
    """One radar return. kind: obstacle | target. pos_ned_m: (3,) local NED metres.
    pos_sigma_m: 1-sigma position noise per axis. vel_ned_m_s / vel_sigma_m_s: measured
    velocity and its noise, if the sensor gives one. radius_m: the object's size if known.
    sensor_id: the sensor's own track id if it has one (the tracker associates either way)."""

    kind: str
    pos_ned_m: Vec3
    pos_sigma_m: float
    vel_ned_m_s: Vec3 | None = None
    vel_sigma_m_s: float | None = None
    radius_m: float | None = None
    sensor_id: SensorId = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "pos_ned_m": list(self.pos_ned_m),
                               "pos_sigma_m": self.pos_sigma_m}
        for name in ("vel_ned_m_s", "vel_sigma_m_s", "radius_m", "sensor_id"):
            value = getattr(self, name)
            if value is not None:
                out[name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class RadarMessage:
    """The detections of one radar scan of UAV ``uav`` measured at ``stamp_s``."""

    stamp_s: float
    uav: int
    detections: tuple[RadarDetection, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"schema": SCHEMA_RADAR, "stamp_s": self.stamp_s, "uav": self.uav, "frame": FRAME,
                "detections": [d.to_json() for d in self.detections]}


@dataclass(frozen=True)
class TargetReport:
    """A found target: pos_ned_m (3,) local NED metres; id if the finder has one."""

    pos_ned_m: Vec3
    id: SensorId = None

    def to_json(self) -> dict[str, Any]:
        return {"pos_ned_m": list(self.pos_ned_m), "id": self.id}


@dataclass(frozen=True)
class TeamMessage:
    """What UAV ``uav`` tells its team. seq increases by one per message from one process
    (it restarts at 0 when the process restarts). explored: (ix, iy, iz, count) new visits
    in the scenario's visit grid since the sender's previous message."""

    uav: int
    seq: int
    stamp_s: float
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    status: str
    mission_complete: bool = False
    targets_found: tuple[TargetReport, ...] = ()
    explored: tuple[tuple[int, int, int, int], ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"schema": SCHEMA_TEAM, "uav": self.uav, "seq": self.seq, "stamp_s": self.stamp_s,
                "frame": FRAME, "pos_ned_m": list(self.pos_ned_m), "vel_ned_m_s": list(self.vel_ned_m_s),
                "status": self.status, "mission_complete": self.mission_complete,
                "targets_found": [t.to_json() for t in self.targets_found],
                "explored": [list(c) for c in self.explored]}


@dataclass(frozen=True)
class VehicleTruth:
    uav: int
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3


@dataclass(frozen=True)
class ObstacleTruth:
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    radius_m: float


@dataclass(frozen=True)
class TargetTruth:
    pos_ned_m: Vec3
    found: bool


@dataclass(frozen=True)
class WorldMessage:
    """Ground truth of the simulated world at ``stamp_s`` (local NED metres)."""

    stamp_s: float
    vehicles: tuple[VehicleTruth, ...] = ()
    obstacles: tuple[ObstacleTruth, ...] = ()
    targets: tuple[TargetTruth, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"schema": SCHEMA_WORLD, "stamp_s": self.stamp_s, "frame": FRAME,
                "vehicles": [{"uav": v.uav, "pos_ned_m": list(v.pos_ned_m),
                              "vel_ned_m_s": list(v.vel_ned_m_s)} for v in self.vehicles],
                "obstacles": [{"pos_ned_m": list(o.pos_ned_m), "vel_ned_m_s": list(o.vel_ned_m_s),
                               "radius_m": o.radius_m} for o in self.obstacles],
                "targets": [{"pos_ned_m": list(t.pos_ned_m), "found": t.found} for t in self.targets]}


Message = RadarMessage | TeamMessage | WorldMessage

# ----------------------------------------------------------------------------- decoding


def _check_schema(f: Fields, expected: str) -> None:
    value = f.raw("schema", optional=True)
    if not isinstance(value, str):
        raise MessageError("schema", "schema", f"must be a string like {expected!r}, got {value!r}")
    name, _, version = value.partition("/")
    want_name, _, want_version = expected.partition("/")
    if name != want_name:
        raise MessageError("schema", "schema", f"expected {expected!r}, got {value[:60]!r}")
    if version != want_version:
        raise MessageError("schema", "schema", f"version {version[:20]!r} of {name} is not supported "
                                               f"(this build reads {want_version})")


def _header(f: Fields, expected: str) -> float:
    _check_schema(f, expected)
    f.choice("frame", (FRAME,))
    return f.number("stamp_s", 0.0, 1.0e12)  # type: ignore[return-value]


def _sensor_id(f: Fields, field: str, limits: MessageLimits) -> SensorId:
    value = f.raw(field, optional=True)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise f.fail(field, f"must be an integer, a string or null, got {type(value).__name__}")
    if isinstance(value, int) and abs(value) > limits.max_seq:
        raise f.fail(field, f"magnitude must be <= {limits.max_seq}")
    if isinstance(value, str) and not 0 < len(value) <= limits.max_id_len:
        raise f.fail(field, f"must be 1-{limits.max_id_len} characters long")
    return value


def _check_freshness(stamp_s: float, now_s: float | None, limits: MessageLimits) -> None:
    if now_s is None:
        return
    age_s = now_s - stamp_s
    if age_s > limits.max_age_s:
        raise MessageError("stale", "stamp_s", f"{age_s:.3f} s old, more than {limits.max_age_s:g} s")
    if -age_s > limits.max_future_s:
        raise MessageError("future", "stamp_s", f"{-age_s:.3f} s in the future, more than "
                                                f"{limits.max_future_s:g} s")


def _check_key(key: str | None, topic: str, uav: int) -> None:
    if key is None:
        return
    try:
        _, key_uav, key_topic = parse_uav_key(key)
    except SwarmKeyError as exc:
        raise MessageError("bad_key", "key", str(exc)) from None
    if key_topic != topic:
        raise MessageError("bad_key", "key", f"a {topic} message arrived on {key!r}")
    if key_uav != uav:
        raise MessageError("spoofed", "uav", f"claims uav {uav} but arrived on {key!r}")


def _detection(f: Fields, limits: MessageLimits) -> RadarDetection:
    det = RadarDetection(
        kind=f.choice("kind", DETECTION_KINDS),
        pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
        pos_sigma_m=f.number("pos_sigma_m", 0.0, limits.max_sigma_m, lo_open=True),  # type: ignore[arg-type]
        vel_ned_m_s=f.vector("vel_ned_m_s", limits.max_speed_m_s, optional=True),
        vel_sigma_m_s=f.number("vel_sigma_m_s", 0.0, limits.max_sigma_m, optional=True, lo_open=True),
        radius_m=f.number("radius_m", 0.0, limits.max_abs_pos_m, optional=True),
        sensor_id=_sensor_id(f, "sensor_id", limits),
    )
    f.done()
    return det


def decode_radar(payload: bytes | str, *, now_s: float | None = None, key: str | None = None,
                 limits: MessageLimits = DEFAULT_LIMITS) -> RadarMessage:
    """Parse and validate a ``swarmsearch.radar/1`` payload.

    now_s: the receiver's clock on the messages' time base; None skips the freshness check.
    key: the key the sample arrived on; if given, it must be a radar key of the same UAV.
    Raises MessageError.
    """
    f = Fields(parse_json_object(payload, limits), "")
    stamp_s = _header(f, SCHEMA_RADAR)
    msg = RadarMessage(stamp_s=stamp_s, uav=f.integer("uav", 0, limits.max_uav - 1),  # type: ignore[arg-type]
                       detections=f.items("detections", limits.max_items, lambda d: _detection(d, limits)))
    f.done()
    _check_key(key, "radar", msg.uav)
    _check_freshness(stamp_s, now_s, limits)
    return msg


def _target_report(f: Fields, limits: MessageLimits) -> TargetReport:
    report = TargetReport(pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
                          id=_sensor_id(f, "id", limits))
    f.done()
    return report


def _explored(f: Fields, limits: MessageLimits) -> tuple[tuple[int, int, int, int], ...]:
    value = f.raw("explored")
    name = f.name("explored")
    if not isinstance(value, list):
        raise MessageError("invalid", name, f"must be a list, got {type(value).__name__}")
    if len(value) > limits.max_cells:
        raise MessageError("invalid", name, f"holds {len(value)} entries, more than the limit of "
                                            f"{limits.max_cells}")
    grid = limits.grid_shape
    out = []
    for i, entry in enumerate(value):
        if (not isinstance(entry, list) or len(entry) != 4
                or any(isinstance(v, bool) or not isinstance(v, int) for v in entry)):
            shown = repr(entry)[:60]
            raise MessageError("invalid", f"{name}[{i}]", f"must be [ix, iy, iz, count] ints, got {shown}")
        ix, iy, iz, count = entry
        if not 1 <= count <= _MAX_COUNT:
            raise MessageError("invalid", f"{name}[{i}]", f"count must be in [1, {_MAX_COUNT}], got {count}")
        if min(ix, iy, iz) < 0 or (grid is not None and not (ix < grid[0] and iy < grid[1] and iz < grid[2])):
            raise MessageError("invalid", f"{name}[{i}]", f"cell {(ix, iy, iz)} lies outside the grid "
                                                          f"{grid if grid is not None else '(>= 0)'}")
        out.append((ix, iy, iz, count))
    return tuple(out)


def decode_team(payload: bytes | str, *, now_s: float | None = None, key: str | None = None,
                limits: MessageLimits = DEFAULT_LIMITS) -> TeamMessage:
    """Parse and validate a ``swarmsearch.team/1`` payload (see :func:`decode_radar` for
    ``now_s`` and ``key``; the key's UAV index must equal the ``uav`` field, else the
    MessageError's reason is ``spoofed``)."""
    f = Fields(parse_json_object(payload, limits), "")
    stamp_s = _header(f, SCHEMA_TEAM)
    msg = TeamMessage(
        uav=f.integer("uav", 0, limits.max_uav - 1),  # type: ignore[arg-type]
        seq=f.integer("seq", 0, limits.max_seq),  # type: ignore[arg-type]
        stamp_s=stamp_s,
        pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
        vel_ned_m_s=f.vector("vel_ned_m_s", limits.max_speed_m_s),  # type: ignore[arg-type]
        status=f.choice("status", TEAM_STATUSES),
        mission_complete=f.boolean("mission_complete"),
        targets_found=f.items("targets_found", limits.max_items, lambda t: _target_report(t, limits)),
        explored=_explored(f, limits),
    )
    f.done()
    _check_key(key, "team", msg.uav)
    _check_freshness(stamp_s, now_s, limits)
    return msg


def _vehicle(f: Fields, limits: MessageLimits) -> VehicleTruth:
    v = VehicleTruth(uav=f.integer("uav", 0, limits.max_uav - 1),  # type: ignore[arg-type]
                     pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
                     vel_ned_m_s=f.vector("vel_ned_m_s", limits.max_speed_m_s))  # type: ignore[arg-type]
    f.done()
    return v


def _obstacle(f: Fields, limits: MessageLimits) -> ObstacleTruth:
    o = ObstacleTruth(pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
                      vel_ned_m_s=f.vector("vel_ned_m_s", limits.max_speed_m_s),  # type: ignore[arg-type]
                      radius_m=f.number("radius_m", 0.0, limits.max_abs_pos_m))  # type: ignore[arg-type]
    f.done()
    return o


def _target_truth(f: Fields, limits: MessageLimits) -> TargetTruth:
    t = TargetTruth(pos_ned_m=f.vector("pos_ned_m", limits.max_abs_pos_m),  # type: ignore[arg-type]
                    found=f.boolean("found"))
    f.done()
    return t


def decode_world(payload: bytes | str, *, now_s: float | None = None,
                 limits: MessageLimits = DEFAULT_LIMITS) -> WorldMessage:
    """Parse and validate a ``swarmsearch.world/1`` payload."""
    f = Fields(parse_json_object(payload, limits), "")
    stamp_s = _header(f, SCHEMA_WORLD)
    msg = WorldMessage(stamp_s=stamp_s,
                       vehicles=f.items("vehicles", limits.max_items, lambda v: _vehicle(v, limits)),
                       obstacles=f.items("obstacles", limits.max_items, lambda o: _obstacle(o, limits)),
                       targets=f.items("targets", limits.max_items, lambda t: _target_truth(t, limits)))
    f.done()
    _check_freshness(stamp_s, now_s, limits)
    return msg


_DECODERS = {SCHEMA_RADAR: decode_radar, SCHEMA_TEAM: decode_team, SCHEMA_WORLD: decode_world}


def encode(msg: Message, limits: MessageLimits = DEFAULT_LIMITS) -> bytes:
    """UTF-8 JSON bytes of ``msg``, checked by the same decoder receivers use (so a sender
    learns of an invalid or oversized message at once: MessageError)."""
    obj: Mapping[str, Any] = msg.to_json()
    payload = dumps(obj)
    _DECODERS[obj["schema"]](payload, limits=limits)  # type: ignore[operator]
    return payload


# Re-exported so callers need one import for the message layer.
__all__ = [
    "DETECTION_KINDS", "FRAME", "SCHEMA_RADAR", "SCHEMA_TEAM", "SCHEMA_WORLD", "TEAM_STATUSES",
    "MessageError", "MessageLimits", "ObstacleTruth", "RadarDetection", "RadarMessage", "TargetReport",
    "TargetTruth", "TeamMessage", "VehicleTruth", "WorldMessage", "decode_radar", "decode_team",
    "decode_world", "encode", "liveliness_key", "radar_key", "team_key", "validate_swarm_id", "world_key",
]
