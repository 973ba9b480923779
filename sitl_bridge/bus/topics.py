"""The topic table of the swarm bus: every zenoh key, who publishes on it, who subscribes.

Every key lives under ``swarmsearch/<swarm-id>/``; :data:`TOPICS` declares each one once:

======  ==================================  ==========  ===========  =====================
topic   key (under ``swarmsearch/<id>/``)   kind        publisher    subscribers
======  ==================================  ==========  ===========  =====================
radar   ``uav/<i>/radar``                   put         feed         agent ``i`` (own key)
team    ``uav/<i>/team``                    put         agent ``i``  every agent, viewers
alive   ``uav/<i>/alive``                   liveliness  agent ``i``  every agent
world   ``world``                           put         feed         viewers
======  ==================================  ==========  ===========  =====================

Derived from the table: the key builders below, the subscriptions, publishers and liveliness
declarations of :class:`sitl_bridge.bus.session.SwarmBus` / ``SwarmFeed``, and the zenoh
access-control rules (:func:`sitl_bridge.bus.security.access_control`, the shipped
``acl-peer.json5``). The message carried by a ``put`` topic names its topic in its own
declaration (``@wire_message(schema, topic=...)`` in :mod:`sitl_bridge.bus.messages`).

Roles: ``agent`` is the per-UAV process and may publish only on keys of its own UAV index
(the ACL grants it the subtree ``swarmsearch/*/uav/<i>/**``); ``feed`` is the simulator's
radar and world feed (or a real radar driver) and may publish for any UAV. A subscriber is
``agent:own`` (each agent its own UAV's key), ``agent:all`` (each agent every UAV's key) or
``viewer`` (``swarmsearch view``, reports).

A swarm id is 1-64 characters of ``[A-Za-z0-9_.-]`` (so no ``*``, ``/``, ``$``, ``#``, ``?``
or whitespace, which zenoh key expressions reserve or which would split a key), and a UAV
index is a decimal integer without sign or leading zeros. :func:`parse_uav_key` reads a key
back and raises :class:`SwarmKeyError` naming what is wrong.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

PREFIX = "swarmsearch"
MAX_SWARM_ID_LEN = 64
UAV_PLACEHOLDER = "{uav}"
#: Every key an agent publishes lies under this subtree of its own UAV index.
AGENT_SUBTREE = "uav/{uav}/"

#: Topic kinds: a put carries a wire message; a liveliness topic carries a zenoh token.
PUT = "put"
LIVELINESS = "liveliness"
#: Publisher roles.
AGENT = "agent"
FEED = "feed"
#: Subscriber roles.
AGENT_OWN = "agent:own"
AGENT_ALL = "agent:all"
VIEWER = "viewer"

_SWARM_ID_RE = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
_INDEX_RE = re.compile(r"0|[1-9][0-9]{0,8}")


class SwarmKeyError(ValueError):
    """A swarm id, UAV index or key expression is malformed; the message says which."""


@dataclass(frozen=True)
class Topic:
    """One row of the topic table.

    name: the topic's name (the last key segment). pattern: the key under
    ``swarmsearch/<swarm-id>/``, ``{uav}`` standing for a UAV index. kind: :data:`PUT` (a
    wire message) or :data:`LIVELINESS` (a zenoh liveliness token). publishers /
    subscribers: roles (module docstring). doc: what travels on it.
    """

    name: str
    pattern: str
    kind: str
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    doc: str

    def __post_init__(self) -> None:
        if self.kind not in (PUT, LIVELINESS):
            raise ValueError(f"topic {self.name}: kind must be {PUT!r} or {LIVELINESS!r}, got {self.kind!r}")
        if not self.pattern.endswith(self.name):
            raise ValueError(f"topic {self.name}: the key pattern {self.pattern!r} must end in the topic's name")
        if AGENT in self.publishers and not self.pattern.startswith(AGENT_SUBTREE):
            raise ValueError(f"topic {self.name}: an agent publishes only under {AGENT_SUBTREE!r}")
        unknown = set(self.publishers) - {AGENT, FEED} | set(self.subscribers) - {AGENT_OWN, AGENT_ALL, VIEWER}
        if unknown:
            raise ValueError(f"topic {self.name}: unknown roles {sorted(unknown)}")

    @property
    def per_uav(self) -> bool:
        """Whether the key holds a UAV index (``uav/<i>/...``)."""
        return UAV_PLACEHOLDER in self.pattern

    def key(self, swarm_id: str, uav: int | None = None) -> str:
        """The concrete key, e.g. ``swarmsearch/<swarm_id>/uav/<uav>/team``."""
        swarm_id = validate_swarm_id(swarm_id)
        if not self.per_uav:
            return f"{PREFIX}/{swarm_id}/{self.pattern}"
        return f"{PREFIX}/{swarm_id}/{self.pattern.replace(UAV_PLACEHOLDER, str(_uav_index(uav)))}"

    def wildcard(self, swarm_id: str) -> str:
        """Every UAV's key of this topic in one swarm (``.../uav/*/<topic>``)."""
        return f"{PREFIX}/{validate_swarm_id(swarm_id)}/{self.pattern.replace(UAV_PLACEHOLDER, '*')}"

    def acl_key(self) -> str:
        """The key expression over every swarm and UAV (``swarmsearch/*/uav/*/<topic>``)."""
        return f"{PREFIX}/*/{self.pattern.replace(UAV_PLACEHOLDER, '*')}"


#: The topic table: one row per key. Add a topic here (and, for a put topic, its message in
#: :mod:`sitl_bridge.bus.messages`); keys, subscriptions and ACL rules follow.
TOPICS: tuple[Topic, ...] = (
    Topic("radar", "uav/{uav}/radar", PUT, publishers=(FEED,), subscribers=(AGENT_OWN,),
          doc="radar scans for UAV i (the simulator's radar or a real driver)"),
    Topic("team", "uav/{uav}/team", PUT, publishers=(AGENT,), subscribers=(AGENT_ALL, VIEWER),
          doc="UAV i's team message"),
    Topic("alive", "uav/{uav}/alive", LIVELINESS, publishers=(AGENT,), subscribers=(AGENT_ALL,),
          doc="UAV i's liveliness token"),
    Topic("world", "world", PUT, publishers=(FEED,), subscribers=(VIEWER,),
          doc="ground truth for viewers and tests"),
)
TOPIC_BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}
UAV_TOPICS = tuple(t.name for t in TOPICS if t.per_uav)
SWARM_TOPICS = tuple(t.name for t in TOPICS if not t.per_uav)


def topic(name: str) -> Topic:
    """The table row of topic ``name``; raises SwarmKeyError for an unknown one."""
    try:
        return TOPIC_BY_NAME[name]
    except KeyError:
        raise SwarmKeyError(f"topic must be one of {list(TOPIC_BY_NAME)}, got {name!r}") from None


def published_by(role: str) -> tuple[Topic, ...]:
    """The topics ``role`` (:data:`AGENT` or :data:`FEED`) publishes, in table order."""
    return tuple(t for t in TOPICS if role in t.publishers)


def subscribed_by(role: str) -> tuple[Topic, ...]:
    """The topics with subscriber role ``role`` (:data:`AGENT_OWN`, ...), in table order."""
    return tuple(t for t in TOPICS if role in t.subscribers)


def validate_swarm_id(swarm_id: str) -> str:
    """Return ``swarm_id`` unchanged if it is usable inside a key, else raise SwarmKeyError."""
    if not isinstance(swarm_id, str) or not _SWARM_ID_RE.fullmatch(swarm_id):
        raise SwarmKeyError(
            f"swarm id {swarm_id!r} must be 1-{MAX_SWARM_ID_LEN} characters of A-Z a-z 0-9 _ . - "
            "(no '*', '/', '$', '#', '?' or whitespace)")
    if swarm_id in (".", ".."):
        raise SwarmKeyError(f"swarm id {swarm_id!r} is reserved")
    return swarm_id


def _uav_index(uav: int | None) -> int:
    if isinstance(uav, bool) or not isinstance(uav, int) or uav < 0:
        raise SwarmKeyError(f"uav index must be an integer >= 0, got {uav!r}")
    return uav


def radar_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/radar``."""
    return TOPIC_BY_NAME["radar"].key(swarm_id, uav)


def team_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/team``."""
    return TOPIC_BY_NAME["team"].key(swarm_id, uav)


def liveliness_key(swarm_id: str, uav: int) -> str:
    """``swarmsearch/<swarm_id>/uav/<uav>/alive`` (a liveliness token, not a publication)."""
    return TOPIC_BY_NAME["alive"].key(swarm_id, uav)


def world_key(swarm_id: str) -> str:
    """``swarmsearch/<swarm_id>/world``."""
    return TOPIC_BY_NAME["world"].key(swarm_id)


def uav_wildcard(swarm_id: str, topic: str) -> str:
    """``swarmsearch/<swarm_id>/uav/*/<topic>``: every UAV's key of one topic."""
    if topic not in UAV_TOPICS:
        raise SwarmKeyError(f"topic must be one of {list(UAV_TOPICS)}, got {topic!r}")
    return TOPIC_BY_NAME[topic].wildcard(swarm_id)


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


def parse_swarm_key(key: str) -> tuple[str, str]:
    """Split ``swarmsearch/<id>/<topic>`` (a topic without a UAV index, e.g. ``world``) into
    ``(swarm_id, topic)``. Raises SwarmKeyError on anything else."""
    parts = str(key).split("/")
    if len(parts) != 3 or parts[0] != PREFIX:
        raise SwarmKeyError(f"key {key!r} is not of the form {PREFIX}/<swarm-id>/<topic>")
    validate_swarm_id(parts[1])
    if parts[2] not in SWARM_TOPICS:
        raise SwarmKeyError(f"key {key!r}: topic {parts[2]!r} is not one of {list(SWARM_TOPICS)}")
    return parts[1], parts[2]
