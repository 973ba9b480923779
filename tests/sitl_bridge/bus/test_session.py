"""The zenoh swarm bus with real zenoh sessions on loopback."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np
import pytest

from sitl_bridge.bus.messages import MessageLimits, RadarDetection, RadarMessage, TeamMessage, VisitMap, encode
from sitl_bridge.bus.session import BusError, SwarmBus, SwarmFeed, zenoh_config
from sitl_bridge.bus.topics import radar_key, team_key
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

REPO = Path(__file__).resolve().parents[3]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def swarm_id() -> str:
    return f"test-{uuid.uuid4().hex[:12]}"


def config(listen_port: int | None = None, connect: tuple[int, ...] = (), **kw) -> object:
    return zenoh_config(listen=[endpoint(listen_port)] if listen_port else [],
                        connect=[endpoint(p) for p in connect], multicast_scouting=False, **kw)


@contextmanager
def mesh(sid: str, n: int, **bus_kw) -> Iterator[list[SwarmBus]]:
    """n buses on loopback, bus k listening on its own port and connecting to all before it."""
    ports = [free_tcp_port() for _ in range(n)]
    with ExitStack() as stack:
        buses = [stack.enter_context(SwarmBus(sid, k, config=config(ports[k], tuple(ports[:k])), **bus_kw))
                 for k in range(n)]
        for bus in buses:
            wait_until(lambda b=bus: len(b.alive_peers()) == n - 1, what="liveliness of every peer")
        yield buses


def team(uav: int, seq: int = 0, stamp_s: float | None = None, **kw) -> TeamMessage:
    return TeamMessage(uav=uav, seq=seq, stamp_s=time.time() if stamp_s is None else stamp_s,
                       pos_ned_m=(float(uav), 0.0, -20.0), vel_ned_m_s=(0.0, 1.0, 0.0), status="searching", **kw)


def collect(bus: SwarmBus, into: list) -> Callable[[], list]:
    def poll() -> list:
        into.extend(bus.poll_team())
        return into
    return poll


@pytest.mark.network
def test_three_buses_exchange_team_messages():
    sid = swarm_id()
    with mesh(sid, 3) as buses:
        got: dict[int, list] = {k: [] for k in range(3)}
        for k, bus in enumerate(buses):
            bus.publish_team(team(k, seq=1, explored=((k, 0, 0, 1),)))
        for k, bus in enumerate(buses):
            poll = collect(bus, got[k])
            wait_until(lambda poll=poll: len(poll()) >= 2, what=f"bus {k} hearing both peers")
        for k in range(3):
            senders = sorted(msg.uav for msg, _ in got[k])
            assert senders == sorted(set(range(3)) - {k})
            for msg, heard_s in got[k]:
                assert msg.explored == ((msg.uav, 0, 0, 1),) and heard_s >= msg.stamp_s - 0.5
            stats = buses[k].stats()
            assert stats["accepted"]["team"] == 2 and stats["published"] == 1
            wait_until(lambda b=buses[k]: b.stats()["dropped"]["own_echo"] == 1, what="own echo counted")


@pytest.mark.network
def test_liveliness_shows_peers_appear_and_leave():
    sid = swarm_id()
    port = free_tcp_port()
    with SwarmBus(sid, 0, config=config(port)) as a:
        b = SwarmBus(sid, 1, config=config(None, (port,))).open()
        try:
            wait_until(lambda: a.alive_peers() == {1}, what="peer 1 alive")
            assert b.alive_peers() == {0}  # history: a was there before b subscribed
        finally:
            b.close()
        wait_until(lambda: a.alive_peers() == set(), what="peer 1 gone")
        events = a.poll_peer_events()
        assert [(e.uav, e.alive) for e in events] == [(1, True), (1, False)]
        assert events[0].at_s <= events[1].at_s


@pytest.mark.network
def test_hostile_publications_are_dropped_and_counted_while_valid_ones_pass(caplog):
    import zenoh

    caplog.set_level(logging.DEBUG, logger="sitl_bridge.bus.session")
    sid = swarm_id()
    port = free_tcp_port()
    limits = MessageLimits(max_bytes=4096, max_age_s=2.0, max_future_s=0.5, grid_shape=(14, 14, 3))
    with SwarmBus(sid, 0, config=config(port), limits=limits) as bus, \
            zenoh.open(config(None, (port,))) as raw:
        key1, key2 = team_key(sid, 1), team_key(sid, 2)
        got: list = []
        poll = collect(bus, got)
        seq = iter(range(10_000))

        def probe() -> bool:
            raw.put(key1, encode(team(1, seq=next(seq))))
            time.sleep(0.05)
            return bool(poll())
        wait_until(probe, what="the raw peer reaching the bus")
        base = bus.stats()
        now = time.time()
        full_map = VisitMap.from_explored(np.ones((14, 14, 3))).to_wire()
        truncated_map = {**full_map, "bits": full_map["bits"][:-8]}
        hostile = {
            "decode": [b"\xff\x00garbage", b"{not json", b"[1,2]"],
            "oversized": [b"{" + b" " * 5000 + b"}"],
            "schema": [json.dumps({**team(1).to_json(), "schema": "swarmsearch.team/9"}).encode()],
            "invalid": [json.dumps({**team(1).to_json(), "seq": -1}).encode(),
                        encode(team(1)).replace(b'"searching"', b'"hacking"'),
                        # full maps: of another grid, truncated
                        encode(team(1, explored_map=VisitMap.from_explored(np.ones((20, 20, 3))))),
                        json.dumps({**team(1).to_json(), "explored_map": truncated_map}).encode()],
            "stale": [encode(team(1, seq=20_000, stamp_s=now - 30.0))],
            "future": [encode(team(1, seq=20_001, stamp_s=now + 30.0))],
            "spoofed": [encode(team(2, seq=20_002))],  # claims uav 2, sent on uav 1's key
            "own_echo": [encode(team(0, seq=20_003))],  # on our own key: someone posing as us
        }
        for reason, payloads in hostile.items():
            for payload in payloads:
                raw.put(team_key(sid, 0) if reason == "own_echo" else key1, payload)
        raw.delete(key1)
        raw.put(key2, encode(team(2, seq=30_000)))  # a valid one after all that
        wait_until(lambda: any(m.uav == 2 for m, _ in poll()), what="the valid message after the garbage")
        stats = bus.stats()
        for reason, payloads in hostile.items():
            assert stats["dropped"][reason] - base["dropped"][reason] == len(payloads), reason
        assert stats["dropped"]["not_put"] - base["dropped"]["not_put"] == 1
        assert stats["dropped"]["internal"] == 0
        assert {m.uav for m, _ in got} == {1, 2}
        assert all(m.seq < 20_000 or m.seq == 30_000 for m, _ in got)
        logged = [r.getMessage() for r in caplog.records if "dropped invalid" in r.getMessage()]
        assert any("explored_map.shape: [20, 20, 3] is not this swarm's visit grid" in m for m in logged), logged
        assert any("explored_map.bits: holds" in m for m in logged), logged


@pytest.mark.network
def test_radar_reaches_only_its_uav_and_spoofed_radar_is_dropped():
    sid = swarm_id()
    port = free_tcp_port()
    with SwarmBus(sid, 0, config=config(port)) as bus, SwarmFeed(sid, config=config(None, (port,))) as feed:
        def scan(uav: int, n: int) -> RadarMessage:
            return RadarMessage(stamp_s=time.time(), uav=uav,
                                detections=tuple(RadarDetection("obstacle", (float(i), 0.0, -10.0), 0.5)
                                                 for i in range(n)))
        got: list = []

        def probe() -> bool:
            feed.publish_radar(scan(0, 1))
            feed.publish_radar(scan(1, 2))  # another UAV's radar: not ours
            time.sleep(0.05)
            got.extend(bus.poll_radar())
            return bool(got)
        wait_until(probe, what="radar reaching the bus")
        feed._put(radar_key(sid, 0), encode(scan(1, 3)))  # uav 1's scan on uav 0's key
        feed.publish_radar(scan(0, 4))
        wait_until(lambda: got.extend(bus.poll_radar()) or any(len(m.detections) == 4 for m, _ in got),
                   what="the last scan")
        assert {m.uav for m, _ in got} == {0}
        assert bus.stats()["dropped"]["spoofed"] == 1


@pytest.mark.network
def test_stale_check_uses_the_injected_clock_and_queues_are_bounded():
    sid = swarm_id()
    port = free_tcp_port()
    sim_time = [1000.0]
    with SwarmBus(sid, 0, config=config(port), clock=lambda: sim_time[0], queue_size=2) as a, \
            SwarmBus(sid, 1, config=config(None, (port,))) as b:
        wait_until(lambda: a.alive_peers() == {1}, what="peer 1")

        def probe() -> bool:
            b.publish_team(team(1, seq=int(sim_time[0]), stamp_s=sim_time[0]))
            time.sleep(0.05)
            return a.stats()["accepted"]["team"] > 0
        wait_until(probe, what="first message")
        a.poll_team()
        base = a.stats()
        for i in range(5):
            b.publish_team(team(1, seq=5000 + i, stamp_s=1000.0))
        b.publish_team(team(1, seq=6000, stamp_s=time.time()))  # wall-clock stamp: "future" for a
        wait_until(lambda: a.stats()["dropped"]["future"] - base["dropped"]["future"] == 1, what="future drop")
        stats = a.stats()
        assert stats["accepted"]["team"] - base["accepted"]["team"] == 5
        assert stats["dropped"]["overflow"] - base["dropped"]["overflow"] == 3
        assert [m.seq for m, _ in a.poll_team()] == [5003, 5004]


@pytest.mark.network
def test_default_configuration_finds_peers_by_multicast_scouting():
    """No endpoints, no file: zenoh's default peer config (multicast scouting) on this host."""
    sid = swarm_id()
    with SwarmBus(sid, 0) as a, SwarmBus(sid, 1) as b:
        wait_until(lambda: a.alive_peers() == {1} and b.alive_peers() == {0}, timeout_s=15,
                   what="multicast discovery")
        got: list = []

        def probe() -> bool:
            b.publish_team(team(1, seq=len(got) + int(time.time())))
            time.sleep(0.05)
            got.extend(a.poll_team())
            return bool(got)
        wait_until(probe, what="a team message over the scouted link")


_CHILD = textwrap.dedent("""
    import sys, time
    from sitl_bridge.bus.session import SwarmBus, zenoh_config
    conf = zenoh_config(connect=[sys.argv[2]], multicast_scouting=False, lease_s=1.0)
    bus = SwarmBus(sys.argv[1], 1, config=conf).open()
    print("up", flush=True)
    time.sleep(120)
""")


@contextmanager
def child_peer(sid: str, port: int) -> Iterator[subprocess.Popen]:
    """UAV 1's bus in another process, connected to ``port``, with a 1 s transport lease."""
    child = subprocess.Popen([sys.executable, "-c", _CHILD, sid, endpoint(port)], cwd=REPO,
                             stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        yield child
    finally:
        child.send_signal(signal.SIGCONT)
        child.kill()
        child.wait(timeout=10)
        child.stdout.close()


@pytest.mark.network
@pytest.mark.parametrize("sig, within_s", [(signal.SIGKILL, 1.0), (signal.SIGSTOP, 3.0)], ids=["kill-9", "sigstop"])
def test_a_killed_or_frozen_peer_is_seen_gone(sig, within_s):
    """kill -9: the kernel closes its sockets, so the peer is gone at once. SIGSTOP (a hung
    process, or a link that went silent): gone when the 1 s transport lease runs out."""
    sid = swarm_id()
    port = free_tcp_port()
    with SwarmBus(sid, 0, config=config(port, lease_s=1.0)) as a, child_peer(sid, port) as child:
        wait_until(lambda: a.alive_peers() == {1}, timeout_s=30, what="child peer alive")
        child.send_signal(sig)
        sent_at = time.monotonic()
        wait_until(lambda: a.alive_peers() == set(), timeout_s=10, what="lost peer gone")
        assert time.monotonic() - sent_at < within_s
        assert [(e.uav, e.alive) for e in a.poll_peer_events()] == [(1, True), (1, False)]


def test_config_errors_name_the_file_or_endpoint(tmp_path):
    with pytest.raises(BusError, match="does not exist"):
        zenoh_config(config_file=tmp_path / "missing.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer", bogus_key: 1 }')
    with pytest.raises(BusError, match=r"bad\.json5.*bogus_key"):
        zenoh_config(config_file=bad)
    with pytest.raises(BusError, match=r"connect/endpoints.*nonsense"):
        zenoh_config(connect=["nonsense"])
    good = tmp_path / "peer.json5"
    good.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } } }')
    conf = zenoh_config(config_file=good, listen=["tcp/127.0.0.1:0"])
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    with pytest.raises(BusError, match="lease_s"):
        zenoh_config(lease_s=0.0)


def test_bus_refuses_bad_identity_and_foreign_messages():
    with pytest.raises(ValueError, match="swarm id"):
        SwarmBus("bad/id", 0)
    with pytest.raises(ValueError, match="uav"):
        SwarmBus("ok", -1)
    bus = SwarmBus("ok", 0)
    with pytest.raises(BusError, match="not open"):
        bus.publish_team(team(0))
