"""Securing the zenoh swarm bus: mutual TLS identities and access control (zenoh 1.x).

Shipped examples (package data, :func:`shipped_config`):

- ``tls-peer.json5``: a peer that speaks only mutual TLS. A peer without a certificate from
  the swarm CA, or speaking plain TCP, gets no session at all.
- ``acl-peer.json5``: the same, plus ``access_control`` rules that every party enforces on
  what it receives (ingress), matched on the certificate's common name: ``uav<i>`` may
  publish (put, delete, liveliness tokens, replies) only under ``swarmsearch/*/uav/<i>/**``;
  ``sitl`` (the simulator's radar and world feed) may put only radar and world messages;
  every member may subscribe to everything under ``swarmsearch/**``. Default: deny, so a
  certificate from the CA with another common name can connect but neither publish nor
  subscribe. The file covers UAVs 0-3 (the paper's team); :func:`access_control` writes the
  same rules for any team size.

The publication rules follow the topic table (:data:`sitl_bridge.bus.topics.TOPICS`): the
feed may put on the keys of the topics whose publisher is ``feed`` (any swarm, any UAV), an
agent on its own subtree, which holds every topic whose publisher is ``agent``. The file's
``access_control`` block is written from them (:mod:`sitl_bridge.bus.acl_example`).

Each party needs its own certificate and key: :func:`with_tls_identity` writes their paths
(and the CA's) into a loaded configuration, so one shipped file serves every agent.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sitl_bridge.bus.config import BusError, first_line
from sitl_bridge.bus.topics import AGENT, AGENT_SUBTREE, FEED, LIVELINESS, PREFIX, published_by

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"  # sitl_bridge/configs (package data)
FEED_NAME = "sitl"
#: Declarations everyone may exchange (subscribing reads; it publishes nothing).
READ_MESSAGES = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
#: What a party publishes: receivers accept these only on the sender's own keys.
PUBLISH_MESSAGES = ("put", "delete", "liveliness_token", "reply")
#: The zenoh ACL message of each topic kind of the table (the feed is granted only these).
_KIND_MESSAGE = {"put": "put", LIVELINESS: "liveliness_token"}


def shipped_config(name: str) -> Path:
    """The path of a shipped example (``tls-peer.json5``, ``acl-peer.json5``, ...)."""
    path = CONFIG_DIR / name
    if not path.is_file():
        available = sorted(p.name for p in CONFIG_DIR.glob("*.json5"))
        raise BusError(f"no shipped zenoh config {name!r} (available: {', '.join(available) or 'none'})")
    return path


def uav_name(uav: int) -> str:
    """The certificate common name of UAV ``uav``'s agent: ``uav<i>``."""
    return f"uav{uav}"


def agent_publish_keys(uav: int) -> list[str]:
    """Where agent ``uav`` may publish: its subtree ``swarmsearch/*/uav/<uav>/**``, which
    holds every topic the table gives the agent role (checked by each :class:`Topic`)."""
    assert published_by(AGENT), "the topic table gives agents nothing to publish"
    return [f"{PREFIX}/*/{AGENT_SUBTREE.replace('{uav}', str(uav))}**"]


def feed_publish_rule() -> tuple[list[str], list[str]]:
    """(messages, key expressions) the feed may publish: the table's feed topics, any swarm
    and any UAV."""
    rows = published_by(FEED)
    messages = list(dict.fromkeys(_KIND_MESSAGE[row.kind] for row in rows))
    return messages, [row.acl_key() for row in rows]


def access_control(n_uav: int, feed_name: str = FEED_NAME) -> dict[str, Any]:
    """zenoh ``access_control`` for a team of ``n_uav`` agents and one radar/world feed,
    subjects matched by certificate common name (see the module docstring). Publication
    rules come from the topic table (:data:`sitl_bridge.bus.topics.TOPICS`)."""
    if not 1 <= n_uav <= 1000:
        raise ValueError(f"n_uav must be in [1, 1000], got {n_uav}")
    members = [uav_name(i) for i in range(n_uav)] + [feed_name]
    everything = [f"{PREFIX}/**"]
    feed_messages, feed_keys = feed_publish_rule()
    rules: list[dict[str, Any]] = [
        {"id": "swarm-reads", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": list(READ_MESSAGES), "key_exprs": everything},
        {"id": "own-publications-out", "permission": "allow", "flows": ["egress"],
         "messages": list(PUBLISH_MESSAGES), "key_exprs": list(everything)},
        {"id": "feed-publishes", "permission": "allow", "flows": ["ingress"], "messages": feed_messages,
         "key_exprs": feed_keys},
    ]
    subjects: list[dict[str, Any]] = [{"id": "swarm", "cert_common_names": members},
                                      {"id": feed_name, "cert_common_names": [feed_name]}]
    policies: list[dict[str, Any]] = [
        {"id": "swarm", "rules": ["swarm-reads", "own-publications-out"], "subjects": ["swarm"]},
        {"id": feed_name, "rules": ["feed-publishes"], "subjects": [feed_name]},
    ]
    for i in range(n_uav):
        name = uav_name(i)
        rules.append({"id": f"{name}-publishes", "permission": "allow", "flows": ["ingress"],
                      "messages": list(PUBLISH_MESSAGES), "key_exprs": agent_publish_keys(i)})
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append({"id": name, "rules": [f"{name}-publishes"], "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def with_tls_identity(conf: Any, root_ca: str | os.PathLike[str], certificate: str | os.PathLike[str],
                      private_key: str | os.PathLike[str]) -> Any:
    """Write the CA and this party's certificate and key (for listening and connecting) into
    ``zenoh.Config`` ``conf``; returns it. Missing files raise BusError naming them."""
    import zenoh

    files = {"root_ca_certificate": root_ca, "listen_certificate": certificate, "listen_private_key": private_key,
             "connect_certificate": certificate, "connect_private_key": private_key}
    for key, path in files.items():
        if not Path(path).is_file():
            raise BusError(f"zenoh TLS {key}: file {str(path)!r} does not exist")
        try:
            conf.insert_json5(f"transport/link/tls/{key}", json.dumps(str(path)))
        except zenoh.ZError as exc:
            raise BusError(f"zenoh config 'transport/link/tls/{key}': {first_line(exc)}") from None
    return conf


def with_access_control(conf: Any, n_uav: int, feed_name: str = FEED_NAME) -> Any:
    """Write :func:`access_control` for ``n_uav`` UAVs into ``conf`` (replacing the file's)."""
    import zenoh

    try:
        conf.insert_json5("access_control", json.dumps(access_control(n_uav, feed_name)))
    except zenoh.ZError as exc:
        raise BusError(f"zenoh config 'access_control': {first_line(exc)}") from None
    return conf
