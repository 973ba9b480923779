"""zenoh configuration for the swarm bus: a JSON5 file or zenoh's defaults, with overrides.

Errors (a missing or malformed file, a bad endpoint) raise :class:`BusError` naming the file
or the configuration key and value.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any


class BusError(ValueError):
    """The bus could not be configured or opened; the message names the file or endpoint."""


def zenoh_config(config_file: str | Path | None = None, listen: Sequence[str] = (),
                 connect: Sequence[str] = (), multicast_scouting: bool | None = None,
                 lease_s: float | None = None) -> Any:
    """A ``zenoh.Config``: from ``config_file`` (JSON5) or zenoh's defaults (a peer), with
    the given endpoints / scouting / transport lease written over it. Raises BusError."""
    import zenoh

    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise BusError(f"zenoh config file {str(path)!r} does not exist")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise BusError(f"zenoh config file {str(path)!r}: {first_line(exc)}") from None
    else:
        conf = zenoh.Config()
    _insert(conf, "listen/endpoints", list(listen), listen)
    _insert(conf, "connect/endpoints", list(connect), connect)
    if multicast_scouting is not None:
        _insert(conf, "scouting/multicast/enabled", bool(multicast_scouting), True)
    if lease_s is not None:
        if not 0.05 <= lease_s <= 3600:
            raise BusError(f"lease_s must lie in [0.05, 3600], got {lease_s!r}")
        _insert(conf, "transport/link/tx/lease", int(lease_s * 1000), True)
    return conf


def _insert(conf: Any, key: str, value: Any, given: Any) -> None:
    import zenoh

    if not given:
        return
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise BusError(f"zenoh config '{key}' = {value!r}: {first_line(exc)}") from None


def first_line(exc: BaseException) -> str:
    text = str(exc).split(" at /", 1)[0]
    return text.splitlines()[0] if text else type(exc).__name__
