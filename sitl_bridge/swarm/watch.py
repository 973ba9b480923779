"""Watch a swarm over zenoh: the simulator's world truth and every UAV's team message.

A :class:`SwarmWatcher` is a context manager around one zenoh session that subscribes to
``swarmsearch/<id>/world`` and ``swarmsearch/<id>/uav/*/team``, validates every sample with
:mod:`sitl_bridge.bus.messages` (a refused one is dropped and counted by reason, never fatal),
keeps the latest world message and the latest team message of each UAV, and hands each
world message to an optional ``on_world`` callback (the launcher records them). It never
publishes and declares no liveliness token, so agents do not count it as a peer.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl_bridge.bus.config import BusError, first_line
from sitl_bridge.bus.messages import MessageError, TeamMessage, WorldMessage, decode_team, decode_world
from sitl_bridge.bus.topics import parse_uav_key, uav_wildcard, validate_swarm_id, world_key

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SwarmSnapshot:
    """What the watcher knows now: the latest world truth (or None), the latest team message
    per UAV index, how many of each were accepted, and drops by reason."""

    world: WorldMessage | None
    team: dict[int, TeamMessage]
    worlds_seen: int
    teams_seen: int
    dropped: dict[str, int]


class SwarmWatcher:
    """Read-only view of swarm ``swarm_id`` (see the module docstring). ``config`` is a ready
    ``zenoh.Config`` (:func:`sitl_bridge.bus.config.zenoh_config`)."""

    def __init__(self, swarm_id: str, *, config: Any = None,
                 on_world: Callable[[WorldMessage], None] | None = None) -> None:
        self.swarm_id = validate_swarm_id(swarm_id)
        self._config = config
        self._on_world = on_world
        self._lock = threading.Lock()
        self._world: WorldMessage | None = None
        self._team: dict[int, TeamMessage] = {}
        self._worlds = self._teams = 0
        self._dropped: Counter[str] = Counter()
        self._session: Any = None
        self._subscribers: list[Any] = []

    def open(self) -> SwarmWatcher:
        """Open the session and subscribe. Raises BusError."""
        import zenoh

        if self._session is not None:
            return self
        try:
            self._session = zenoh.open(self._config if self._config is not None else zenoh.Config())
            self._subscribers.append(self._session.declare_subscriber(world_key(self.swarm_id), self._world_sample))
            self._subscribers.append(self._session.declare_subscriber(uav_wildcard(self.swarm_id, "team"),
                                                                      self._team_sample))
        except zenoh.ZError as exc:
            self.close()
            raise BusError(f"cannot open the zenoh session of the swarm watcher: {first_line(exc)}") from None
        return self

    def close(self) -> None:
        session, self._session = self._session, None
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except Exception:  # closing goes on whatever one subscriber says
                log.debug("undeclare failed", exc_info=True)
        self._subscribers.clear()
        if session is not None:
            session.close()

    def __enter__(self) -> SwarmWatcher:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connected_peers(self) -> int | None:
        """How many zenoh peers and routers the session is connected to now (None: not open)."""
        session = self._session
        if session is None:
            return None
        try:
            return len(list(session.info.peers_zid())) + len(list(session.info.routers_zid()))
        except Exception:  # a closing session: unknown, not an error
            log.debug("zenoh session info failed", exc_info=True)
            return None

    def snapshot(self) -> SwarmSnapshot:
        with self._lock:
            return SwarmSnapshot(self._world, dict(self._team), self._worlds, self._teams, dict(self._dropped))

    # ------------------------------------------------------------------ zenoh threads

    def _drop(self, reason: str) -> None:
        with self._lock:
            self._dropped[reason] += 1

    def _world_sample(self, sample: Any) -> None:
        try:
            msg = decode_world(sample.payload.to_bytes())
        except MessageError as err:
            self._drop(err.reason)
            return
        except Exception:  # nothing may escape into zenoh's threads
            self._drop("internal")
            log.exception("world sample handler failed")
            return
        with self._lock:
            self._world = msg
            self._worlds += 1
        if self._on_world is not None:
            try:
                self._on_world(msg)
            except Exception:
                self._drop("internal")
                log.exception("world callback failed")

    def _team_sample(self, sample: Any) -> None:
        key = str(sample.key_expr)
        try:
            parse_uav_key(key)
            msg = decode_team(sample.payload.to_bytes(), key=key)
        except MessageError as err:
            self._drop(err.reason)
            return
        except ValueError:
            self._drop("bad_key")
            return
        except Exception:
            self._drop("internal")
            log.exception("team sample handler failed")
            return
        with self._lock:
            self._team[msg.uav] = msg
            self._teams += 1


class WorldRecorder:
    """Appends each world message as one JSON line (called on zenoh's threads)."""

    def __init__(self, path: Path, append: bool = False) -> None:
        self._file = open(path, "a" if append else "w", encoding="utf-8", buffering=1)  # noqa: SIM115 - closed in close()
        self._lock = threading.Lock()

    def __call__(self, msg: WorldMessage) -> None:
        line = json.dumps(msg.to_json(), separators=(",", ":")) + "\n"
        with self._lock:
            if not self._file.closed:
                self._file.write(line)

    def close(self) -> None:
        with self._lock:
            self._file.close()
