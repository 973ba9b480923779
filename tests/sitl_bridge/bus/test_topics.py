"""The topic table and what is derived from it: key builders, the agent's subscriptions and
publications, the access-control rules and the shipped ACL example."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import zenoh

from sitl_bridge.bus import acl_example, topics
from sitl_bridge.bus.security import access_control, shipped_config
from sitl_bridge.bus.session import SwarmBus
from sitl_bridge.bus.topics import AGENT, AGENT_ALL, AGENT_OWN, FEED, LIVELINESS, PUT, Topic


def test_the_table_holds_each_topic_once_under_the_swarm_prefix() -> None:
    names = [t.name for t in topics.TOPICS]
    assert len(set(names)) == len(names) and {"radar", "team", "alive", "world"} <= set(names)
    assert set(topics.UAV_TOPICS) | set(topics.SWARM_TOPICS) == set(names)
    assert {"radar", "team", "alive"} <= set(topics.UAV_TOPICS) and "world" in topics.SWARM_TOPICS
    for row in topics.TOPICS:
        key = row.key("s1", 7) if row.per_uav else row.key("s1")
        assert key.startswith("swarmsearch/s1/") and key.endswith("/" + row.name)
        assert zenoh.KeyExpr(row.wildcard("s1")).includes(zenoh.KeyExpr(key))
        assert zenoh.KeyExpr(row.acl_key()).includes(zenoh.KeyExpr(key))


def test_key_builders_are_the_table_rows() -> None:
    assert topics.radar_key("a", 3) == topics.topic("radar").key("a", 3) == "swarmsearch/a/uav/3/radar"
    assert topics.team_key("a", 0) == "swarmsearch/a/uav/0/team"
    assert topics.liveliness_key("a", 12) == "swarmsearch/a/uav/12/alive"
    assert topics.world_key("a") == topics.topic("world").key("a") == "swarmsearch/a/world"
    assert topics.uav_wildcard("a", "alive") == "swarmsearch/a/uav/*/alive"
    with pytest.raises(topics.SwarmKeyError, match="topic must be one of"):
        topics.uav_wildcard("a", "world")
    with pytest.raises(topics.SwarmKeyError, match="uav index"):
        topics.topic("team").key("a")  # a per-UAV topic needs the index


def test_swarm_keys_parse_back() -> None:
    assert topics.parse_swarm_key("swarmsearch/a-1/world") == ("a-1", "world")
    for bad in ("swarmsearch/a/team", "swarmsearch/a*/world", "other/a/world", "swarmsearch/a/uav/1/team"):
        with pytest.raises(topics.SwarmKeyError):
            topics.parse_swarm_key(bad)


@pytest.mark.parametrize("row, error", [
    (dict(name="x", pattern="uav/{uav}/x", kind="get"), "kind must be"),
    (dict(name="x", pattern="uav/{uav}/y", kind=PUT), "must end in the topic's name"),
    (dict(name="x", pattern="x", kind=PUT, publishers=(AGENT,)), "an agent publishes only under"),
    (dict(name="x", pattern="x", kind=PUT, subscribers=("everyone",)), "unknown roles"),
])
def test_malformed_rows_are_refused(row: dict, error: str) -> None:
    with pytest.raises(ValueError, match=error):
        Topic(**{"publishers": (FEED,), "subscribers": (AGENT_ALL,), "doc": "", **row})


def test_the_agents_subscriptions_and_publications_come_from_the_table() -> None:
    bus = SwarmBus("s1", 2)
    subscribed = [(row.name, key) for row, key in bus.subscriptions()]
    expected = [(row.name, row.wildcard("s1") if AGENT_ALL in row.subscribers else row.key("s1", 2))
                for row in topics.TOPICS if {AGENT_ALL, AGENT_OWN} & set(row.subscribers)]
    assert subscribed == expected
    assert {("radar", "swarmsearch/s1/uav/2/radar"), ("team", "swarmsearch/s1/uav/*/team"),
            ("alive", "swarmsearch/s1/uav/*/alive")} <= set(subscribed)
    assert ("world", "swarmsearch/s1/world") not in subscribed
    assert bus.own_keys() == {row.name: row.key("s1", 2) for row in topics.published_by(AGENT)}
    assert bus.own_keys().items() >= {"team": "swarmsearch/s1/uav/2/team",
                                      "alive": "swarmsearch/s1/uav/2/alive"}.items()
    without_radar = [name for name, _ in subscribed if name != "radar"]
    assert [row.name for row, _ in SwarmBus("s1", 2, subscribe_radar=False).subscriptions()] == without_radar
    assert set(bus.stats()["accepted"]) == {name for name, _ in subscribed if topics.topic(name).kind == PUT}


def _allowed(acl: dict, subject: str, message: str, key: str) -> bool:
    """Whether ``subject`` (a certificate common name) may have ``message`` on ``key`` accepted
    (ingress) under ``acl``: some allow rule of one of its policies matches."""
    subjects = {s["id"] for s in acl["subjects"] if subject in s["cert_common_names"]}
    rule_ids = {r for p in acl["policies"] if set(p["subjects"]) & subjects for r in p["rules"]}
    return any(r["id"] in rule_ids and "ingress" in r["flows"] and message in r["messages"]
               and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in r["key_exprs"])
               for r in acl["rules"])


@pytest.mark.parametrize("n_uav", [1, 4, 6])
def test_each_role_may_publish_exactly_the_table_s_topics(n_uav: int) -> None:
    acl = access_control(n_uav)
    for row in topics.TOPICS:
        message = "liveliness_token" if row.kind == LIVELINESS else "put"
        for uav in range(n_uav):
            key = row.key("field1", uav) if row.per_uav else row.key("field1")
            assert _allowed(acl, "sitl", message, key) == (FEED in row.publishers), (row.name, key)
            # an agent is granted its whole subtree: every agent topic, and radar on its own key
            # (which would concern only itself), never a swarm-wide key such as world
            in_own_subtree = row.pattern.startswith(topics.AGENT_SUBTREE)
            assert AGENT not in row.publishers or in_own_subtree
            assert _allowed(acl, f"uav{uav}", message, key) == in_own_subtree, (row.name, key)
            if row.per_uav:  # never another UAV's key
                other = row.key("field1", uav + 1)
                assert not _allowed(acl, f"uav{uav}", message, other), (row.name, other)
            assert not _allowed(acl, "guest", message, key)


def test_the_shipped_acl_example_is_written_from_the_table() -> None:
    assert acl_example.shipped_block() == acl_example.render_access_control()
    assert acl_example.main(["--check"]) == 0
    # (that the file's parsed rules equal access_control(4): test_security)


def test_a_stale_acl_example_is_found_and_rewritten(tmp_path: Path) -> None:
    copy = tmp_path / "acl-peer.json5"
    shutil.copy(shipped_config("acl-peer.json5"), copy)
    text = copy.read_text()
    copy.write_text(text.replace('"swarmsearch/*/uav/0/**"', '"swarmsearch/*/uav/0/team"'))
    assert acl_example.shipped_block(copy) != acl_example.render_access_control()
    assert acl_example.update_shipped_example(copy) is True
    assert copy.read_text() == text
    assert acl_example.update_shipped_example(copy) is False
