"""Zenoh key expressions of the swarm bus.

Every key lives under ``swarmsearch/<swarm-id>/``:

==============================================  ==========================================
``swarmsearch/<id>/uav/<i>/radar``              radar detections for UAV ``i`` (0-based)
``swarmsearch/<id>/uav/<i>/team``               UAV ``i``'s team message
``swarmsearch/<id>/uav/<i>/alive``              UAV ``i``'s liveliness token
``swarmsearch/<id>/world``                      ground truth for viewers and tests
==============================================  ==========================================

A swarm id is 1-64 characters of ``[A-Za-z0-9_.-]`` (so no ``*``, ``/``, ``$``, ``#``, ``?``
or whitespace, which zenoh key expressions reserve or which would split a key), and a UAV
index is a decimal integer without sign or leading zeros. :func:`parse_uav_key` reads a key
back and raises :class:`SwarmKeyError` naming what is wrong.
"""

from __future__ import annotations

import re

PREFIX = "swarmsearch"
UAV_TOPICS = ("radar", "team", "alive")
MAX_SWARM_ID_LEN = 64

_SWARM_ID_RE = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
_INDEX_RE = re.compile(r"0|[1-9][0-9]{0,8}")


class SwarmKeyError(ValueError):
    """A swarm id, UAV index or key expression is malformed; the message says which."""


def validate_swarm_id(swarm_id: str) -> str:
    """Return ``swarm_id`` unchanged if it is usable inside a key, else raise SwarmKeyError."""
    if not isinstance(swarm_id, str) or not _SWARM_ID_RE.fullmatch(swarm_id):
        raise SwarmKeyError(
            f"swarm id {swarm_id!r} must be 1-{MAX_SWARM_ID_LEN} characters of A-Z a-z 0-9 _ . - "
            "(no '*', '/', '$', '#', '?' or whitespace)")
    if swarm_id in (".", ".."):
        raise SwarmKeyError(f"swarm id {swarm_id!r} is reserved")
    return swarm_id


def _uav_index(uav: int) -> int:
    if isinstance(uav, bool) or not isinstance(uav, int) or uav < 0:
        raise SwarmKeyError(f"uav index must be an integer >= 0, got {uav!r}")
    return uav


def _uav_key(swarm_id: str, uav: int, topic: str) -> str:
    return f"{PREFIX}/{validate_swarm_id(swarm_id)}/uav/{_uav_index(uav)}/{topic}"


def radar_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/radar``."""
    return _uav_key(swarm_id, uav, "radar")


def team_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/team``."""
    return _uav_key(swarm_id, uav, "team")


def liveliness_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/alive`` (a liveliness token, not a publication)."""
    return _uav_key(swarm_id, uav, "alive")


def world_key(swarm_id: str) -> str:
    """``swarmsearch/<swarm_id>/world``."""
    return f"{PREFIX}/{validate_swarm_id(swarm_id)}/world"


def uav_wildcard(swarm_id: str, topic: str) -> str:
    """``swarmsearch/<swarm_id>/uav/*/<topic>``: every UAV's key of one topic."""
    if topic not in UAV_TOPICS:
        raise SwarmKeyError(f"topic must be one of {list(UAV_TOPICS)}, got {topic!r}")
    return f"{PREFIX}/{validate_swarm_id(swarm_id)}/uav/*/{topic}"


def parse_uav_key(key: str) -> tuple[str, int, str]:
    """Split ``swarmsearch/<id>/uav/<i>/<topic>`` into ``(swarm_id, i, topic)``.

    Raises SwarmKeyError on anything else (another prefix, a bad id, index or topic).
    """
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != PREFIX or parts[2] != "uav":
        raise SwarmKeyError(f"key {key!r} is not of the form {PREFIX}/<swarm-id>/uav/<i>/<topic>")
    swarm_id, index, topic = parts[1], parts[3], parts[4]
    validate_swarm_id(swarm_id)
    if not _INDEX_RE.fullmatch(index):
        raise SwarmKeyError(f"key {key!r}: uav index {index!r} is not a non-negative integer")
    if topic not in UAV_TOPICS:
        raise SwarmKeyError(f"key {key!r}: topic {topic!r} is not one of {list(UAV_TOPICS)}")
    return swarm_id, int(index), topic
