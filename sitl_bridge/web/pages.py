"""The JSON messages the page reads, one WebSocket text frame each.

Every message is an object with a ``type``:

- ``hello`` (first, to every page): ``mode`` ``"live"`` or ``"replay"``, ``swarm_id``,
  ``world_key`` (the zenoh key of the world truth), ``box_m`` ([east, north, up] metres of
  the scenario box, or null: the page then spans what the world holds), ``clock_origin_s``
  (the stamp the page's clock counts from, or null: the first world stamp it sees),
  ``speed`` (replay: simulated seconds per wall second);
- ``world``: ``world`` (a ``swarmsearch.world/1`` object as on the bus: local NED metres),
  ``team`` ({uav index: :func:`team_summary`}), ``worlds_seen``, ``dropped`` ({reason: count});
- ``status`` (about once a second while live): ``state`` ``"waiting"`` or ``"live"``,
  ``reason`` (why it is waiting, in words, or ""), ``worlds_seen``, ``teams_seen``, ``dropped``;
- ``recording`` (replay): ``worlds`` (every recorded ``swarmsearch.world/1`` object, in
  order), ``refused`` (lines of the recording that did not decode).
"""

from __future__ import annotations

from typing import Any

from sitl_bridge.bus.messages import TeamMessage
from sitl_bridge.swarm.watch import SwarmSnapshot


def hello(*, mode: str, swarm_id: str, world_key: str, box_m: tuple[float, float, float] | None,
          clock_origin_s: float | None = None, speed: float = 1.0) -> dict[str, Any]:
    """The first message a page gets (see the module docstring)."""
    return {"type": "hello", "mode": mode, "swarm_id": swarm_id, "world_key": world_key,
            "box_m": list(box_m) if box_m is not None else None, "clock_origin_s": clock_origin_s, "speed": speed}


def team_summary(msg: TeamMessage) -> dict[str, Any]:
    """What the page shows of a team message: status, what the UAV knows (targets found, as
    local NED metres), its own position (NED m) and stamp (s). The explored cells stay out."""
    return {"uav": msg.uav, "seq": msg.seq, "stamp_s": msg.stamp_s, "status": msg.status,
            "mission_complete": msg.mission_complete, "pos_ned_m": list(msg.pos_ned_m),
            "targets_found": [list(t.pos_ned_m) for t in msg.targets_found]}


def world_update(snapshot: SwarmSnapshot) -> dict[str, Any] | None:
    """The ``world`` message of a watcher's snapshot, or None before any world truth."""
    if snapshot.world is None:
        return None
    return {"type": "world", "world": snapshot.world.to_json(),
            "team": {str(uav): team_summary(msg) for uav, msg in sorted(snapshot.team.items())},
            "worlds_seen": snapshot.worlds_seen, "dropped": dict(snapshot.dropped)}


def status(snapshot: SwarmSnapshot, reason: str) -> dict[str, Any]:
    """The ``status`` message: waiting (with ``reason``) until the first world truth, then live."""
    return {"type": "status", "state": "waiting" if snapshot.world is None else "live", "reason": reason,
            "worlds_seen": snapshot.worlds_seen, "teams_seen": snapshot.teams_seen,
            "dropped": dict(snapshot.dropped)}


def recording(worlds: list[dict[str, Any]], refused: int) -> dict[str, Any]:
    """The ``recording`` message of a replay: every world object in order."""
    return {"type": "recording", "worlds": worlds, "refused": refused}
