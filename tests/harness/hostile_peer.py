"""A hostile zenoh peer's payloads: what a broken or malicious swarm member might publish.

:func:`team_attack` and :func:`radar_attack` give, for one round, (class, key, payload) triples
that a receiver must drop; each class names the drop reason the swarm bus counts it under
(:data:`sitl_bridge.bus.wire.DROP_REASONS`):

======================  =========================================================  ==========
class                   payload                                                    reason
======================  =========================================================  ==========
garbage                 random bytes (seeded)                                      decode
oversized               a 70,000-byte JSON object (above ``max_bytes`` 65,536)     oversized
wrong_schema            a team message claiming ``swarmsearch.team/9``             schema
bad_field               a team message whose position is a string                 invalid
stale                   a valid team message stamped 60 s in the past              stale
future                  a valid team message stamped 60 s ahead                    future
spoofed                 UAV k's key, a message claiming UAV (k + 1) mod n_uav     spoofed
map_other_grid          a full map (``explored_map``) of a 3 x 3 x 3 grid           invalid
map_garbled             a full map whose ``bits`` are not base64                    invalid
not_a_member            UAV ``n_uav + 5``'s key and id (a UAV the team lacks)      invalid
======================  =========================================================  ==========

(``map_other_grid`` is refused by a receiver that knows its scenario's grid, as agents do.)
Every message that parses carries a fake target (:data:`FAKE_TARGET_NED_M`), so any that got
through would show up as a wrong target in the team's knowledge. What validation cannot
catch, by design, is a well-formed, fresh message on a member's own key that lies: that
takes authentication (the shipped zenoh TLS and access-control configurations).
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np

from sitl_bridge.bus.messages import SCHEMA_RADAR, SCHEMA_TEAM
from sitl_bridge.bus.topics import radar_key, team_key

#: A target position (local NED m) where the paper scenario has none.
FAKE_TARGET_NED_M = (70.0, 70.0, -15.0)
TEAM_CLASSES = {"garbage": "decode", "oversized": "oversized", "wrong_schema": "schema", "bad_field": "invalid",
                "stale": "stale", "future": "future", "spoofed": "spoofed", "map_other_grid": "invalid",
                "map_garbled": "invalid"}
RADAR_CLASSES = {"garbage": "decode", "stale": "stale", "future": "future"}
NOT_A_MEMBER_REASON = "invalid"


def _team(uav: int, stamp_s: float, seq: int) -> dict:
    return {"schema": SCHEMA_TEAM, "uav": uav, "seq": seq, "stamp_s": stamp_s, "frame": "local_ned",
            "pos_ned_m": [10.0, 10.0, -20.0], "vel_ned_m_s": [0.0, 0.0, 0.0], "status": "searching",
            "mission_complete": True, "targets_found": [{"pos_ned_m": list(FAKE_TARGET_NED_M), "id": None}],
            "explored": [[0, 0, 0, 1]]}


def _radar(uav: int, stamp_s: float) -> dict:
    return {"schema": SCHEMA_RADAR, "stamp_s": stamp_s, "uav": uav, "frame": "local_ned",
            "detections": [{"kind": "target", "pos_ned_m": list(FAKE_TARGET_NED_M), "pos_sigma_m": 0.5}]}


def _bytes(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


def _garbage(rng: np.random.Generator) -> bytes:
    raw = rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
    return b"\xff" + raw  # never valid UTF-8, so never a JSON object by chance


def team_attack(swarm_id: str, uav: int, n_uav: int, now_s: float, rng: np.random.Generator,
                seq: int = 10**6) -> Iterator[tuple[str, str, bytes]]:
    """One round of every team class on UAV ``uav``'s team key, in a team of ``n_uav``
    (now_s: the swarm clock)."""
    key = team_key(swarm_id, uav)
    yield "garbage", key, _garbage(rng)
    oversized = _team(uav, now_s, seq)
    oversized["status"] = "x" * 70_000
    yield "oversized", key, _bytes(oversized)
    wrong = _team(uav, now_s, seq)
    wrong["schema"] = "swarmsearch.team/9"
    yield "wrong_schema", key, _bytes(wrong)
    bad = _team(uav, now_s, seq)
    bad["pos_ned_m"] = ["north", 0.0, 0.0]
    yield "bad_field", key, _bytes(bad)
    yield "stale", key, _bytes(_team(uav, now_s - 60.0, seq))
    yield "future", key, _bytes(_team(uav, now_s + 60.0, seq))
    yield "spoofed", key, _bytes(_team((uav + 1) % n_uav, now_s, seq))
    other_grid = _team(uav, now_s, seq)
    other_grid["explored_map"] = {"shape": [3, 3, 3], "bits": "////4A=="}  # valid, but no scenario's grid
    yield "map_other_grid", key, _bytes(other_grid)
    garbled = _team(uav, now_s, seq)
    garbled["explored_map"] = {"shape": [14, 14, 3], "bits": "not base64!" * 9 + "A"}
    yield "map_garbled", key, _bytes(garbled)


def not_a_member(swarm_id: str, n_uav: int, now_s: float, seq: int = 10**6) -> tuple[str, str, bytes]:
    """A valid-looking team message from UAV ``n_uav + 5``, on its own key."""
    uav = n_uav + 5
    return "not_a_member", team_key(swarm_id, uav), _bytes(_team(uav, now_s, seq))


def radar_attack(swarm_id: str, uav: int, now_s: float,
                 rng: np.random.Generator) -> Iterator[tuple[str, str, bytes]]:
    """One round of every radar class on UAV ``uav``'s radar key."""
    key = radar_key(swarm_id, uav)
    yield "garbage", key, _garbage(rng)
    yield "stale", key, _bytes(_radar(uav, now_s - 60.0))
    yield "future", key, _bytes(_radar(uav, now_s + 60.0))
