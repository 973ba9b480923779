"""The shipped zenoh security examples with real zenoh sessions on loopback TLS: mutual TLS
keeps out peers without a swarm certificate, and access control keeps each agent's
publications under its own keys. Certificates are made at test time (openssl)."""

from __future__ import annotations

import json
import time
import uuid
from contextlib import ExitStack
from typing import Any

import pytest

from sitl_bridge.bus.messages import RadarDetection, RadarMessage, TeamMessage, encode
from sitl_bridge.bus.security import access_control, shipped_config, with_access_control, with_tls_identity
from sitl_bridge.bus.session import BusError, SwarmBus, SwarmFeed, zenoh_config
from sitl_bridge.bus.topics import liveliness_key, radar_key, team_key
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until
from tests.harness.zenoh_pki import Identity, make_ca, make_identity

NEGATIVE_WAIT_S = 2.0  # how long something that must not happen is given to happen


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Identity]:
    directory = tmp_path_factory.mktemp("pki")
    swarm_ca, rogue_ca = make_ca(directory, "swarm-ca"), make_ca(directory, "rogue-ca")
    ids = {name: make_identity(directory, name, swarm_ca) for name in ("uav0", "uav1", "uav2", "sitl", "guest")}
    rogue_dir = directory / "rogue"
    rogue_dir.mkdir()
    ids["rogue"] = make_identity(rogue_dir, "uav1", rogue_ca)  # claims uav1, from another CA
    return ids


def secured(example: str, who: Identity, listen: int | None = None, connect: int | None = None) -> Any:
    """The shipped ``example`` with ``who``'s certificate, on explicit loopback TLS endpoints."""
    conf = zenoh_config(shipped_config(example), listen=[f"tls/127.0.0.1:{listen}"] if listen else [],
                        connect=[f"tls/127.0.0.1:{connect}"] if connect else [], multicast_scouting=False)
    if not listen:
        conf.insert_json5("listen/endpoints", "[]")
    return with_tls_identity(conf, who.ca, who.certificate, who.private_key)


def team(uav: int, seq: int) -> TeamMessage:
    return TeamMessage(uav=uav, seq=seq, stamp_s=time.time(), pos_ned_m=(float(uav), 0.0, -20.0),
                       vel_ned_m_s=(0.0, 1.0, 0.0), status="searching")


def scan(uav: int, n: int) -> RadarMessage:
    return RadarMessage(stamp_s=time.time(), uav=uav, detections=tuple(
        RadarDetection("obstacle", (float(i), 0.0, -10.0), 0.5) for i in range(n)))


def sid() -> str:
    return f"sec-{uuid.uuid4().hex[:10]}"


def test_shipped_examples_load_and_the_acl_is_the_generated_one() -> None:
    import zenoh

    acl_file = zenoh.Config.from_file(str(shipped_config("acl-peer.json5")))
    generated = with_access_control(zenoh.Config(), 4)
    assert json.loads(acl_file.get_json("access_control")) == json.loads(generated.get_json("access_control"))
    tls = json.loads(zenoh.Config.from_file(str(shipped_config("tls-peer.json5"))).get_json("transport/link"))
    assert tls["protocols"] == ["tls"] and tls["tls"]["enable_mtls"] is True
    rules = {r["id"]: r for r in access_control(6)["rules"]}
    assert rules["uav5-publishes"]["key_exprs"] == ["swarmsearch/*/uav/5/**"]
    with pytest.raises(BusError, match=r"no shipped zenoh config 'nope\.json5'"):
        shipped_config("nope.json5")
    with pytest.raises(BusError, match=r"listen_certificate.*does not exist"):
        with_tls_identity(zenoh.Config(), __file__, "/no/such/cert.pem", __file__)


@pytest.mark.network
@pytest.mark.parametrize("intruder", ["rogue_ca_certificate", "no_client_certificate", "plain_tcp"])
def test_peer_without_a_swarm_certificate_gets_no_session(pki: dict[str, Identity], intruder: str) -> None:
    import zenoh

    port = free_tcp_port()
    swarm = sid()
    with ExitStack() as stack:
        bus = stack.enter_context(SwarmBus(swarm, 0, config=secured("tls-peer.json5", pki["uav0"], listen=port)))
        # positive control: a member with a swarm certificate connects and is heard
        member = stack.enter_context(SwarmBus(swarm, 1, config=secured("tls-peer.json5", pki["uav1"], connect=port)))
        started = time.monotonic()
        wait_until(lambda: bus.alive_peers() == {1}, what="the member's liveliness over mutual TLS")
        member.publish_team(team(1, 1))
        wait_until(lambda: any(m.uav == 1 for m, _ in bus.poll_team()), what="the member's team message")
        connect_s = time.monotonic() - started

        if intruder == "rogue_ca_certificate":
            conf = secured("tls-peer.json5", pki["rogue"], connect=port)
        elif intruder == "no_client_certificate":  # trusts the swarm CA, has no certificate
            conf = zenoh_config(listen=[], connect=[f"tls/127.0.0.1:{port}"], multicast_scouting=False)
            conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(pki["uav0"].ca)))
        else:
            conf = zenoh_config(connect=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False)
        raw = stack.enter_context(zenoh.open(conf))
        token = raw.liveliness().declare_token(liveliness_key(swarm, 2))
        deadline = time.monotonic() + max(NEGATIVE_WAIT_S, 3 * connect_s)
        while time.monotonic() < deadline:
            raw.put(team_key(swarm, 2), encode(team(2, 5)))
            time.sleep(0.1)
        assert list(raw.info.peers_zid()) == [], f"{intruder}: the intruder got a session"
        assert bus.peers_connected() == 1, "the swarm peer accepted a session besides the member's"
        assert bus.alive_peers() == {1}
        assert [m for m, _ in bus.poll_team() if m.uav == 2] == []
        assert bus.stats()["accepted"]["team"] == 1
        token.undeclare()


@pytest.mark.network
def test_acl_lets_each_agent_publish_only_under_its_own_key(pki: dict[str, Identity]) -> None:
    import zenoh

    port = free_tcp_port()
    swarm = sid()
    with ExitStack() as stack:
        bus = stack.enter_context(SwarmBus(swarm, 0, config=secured("acl-peer.json5", pki["uav0"], listen=port)))
        uav1 = stack.enter_context(zenoh.open(secured("acl-peer.json5", pki["uav1"], connect=port)))
        feed = stack.enter_context(SwarmFeed(swarm, config=secured("acl-peer.json5", pki["sitl"], connect=port)))
        heard: list[TeamMessage] = []
        radar: list[RadarMessage] = []

        def drain() -> None:
            heard.extend(m for m, _ in bus.poll_team())
            radar.extend(m for m, _ in bus.poll_radar())

        seq = iter(range(1, 10_000))

        def probe() -> bool:  # uav1's own key, until the transport is up
            uav1.put(team_key(swarm, 1), encode(team(1, next(seq))))
            time.sleep(0.05)
            drain()
            return bool(heard)
        wait_until(probe, what="uav1's publication on its own key")

        # uav1 (a member, with a valid certificate) tries to speak for uav 2 and for the radar
        tokens = [uav1.liveliness().declare_token(liveliness_key(swarm, 2)),
                  uav1.liveliness().declare_token(liveliness_key(swarm, 1))]  # declared after the spoof
        uav1.put(team_key(swarm, 2), encode(team(2, 500)))
        uav1.put(radar_key(swarm, 0), encode(scan(0, 7)))
        uav1.delete(team_key(swarm, 0))
        uav1.put(team_key(swarm, 1), encode(team(1, 1000)))  # sentinel: same session, after the spoofs
        wait_until(lambda: drain() or any(m.seq == 1000 for m in heard), what="the sentinel")
        wait_until(lambda: 1 in bus.alive_peers(), what="uav1's own liveliness token")
        assert {m.uav for m in heard} == {1}, "a publication outside uav1's keys reached the bus"
        assert 2 not in bus.alive_peers(), "uav1's token on uav 2's key reached the bus"
        assert radar == [], "uav1's scan on uav 0's radar key reached the bus"
        stats = bus.stats()
        assert stats["dropped"]["spoofed"] == 0 and stats["dropped"]["not_put"] == 0  # never even arrived

        # the simulator's feed may publish radar
        def radar_probe() -> bool:
            feed.publish_radar(scan(0, 3))
            time.sleep(0.05)
            drain()
            return bool(radar)
        wait_until(radar_probe, what="the sitl feed's radar")
        assert {len(m.detections) for m in radar} == {3}

        # a certificate of the CA with a common name outside the ACL connects but gets nothing through
        guest = stack.enter_context(zenoh.open(secured("acl-peer.json5", pki["guest"], connect=port)))
        got_by_guest: list[str] = []
        guest.declare_subscriber("swarmsearch/**", lambda s: got_by_guest.append(str(s.key_expr)))
        wait_until(lambda: len(list(guest.info.peers_zid())) == 1, what="the guest's session")
        before = len(heard)
        deadline = time.monotonic() + NEGATIVE_WAIT_S
        while time.monotonic() < deadline:
            guest.put(team_key(swarm, 3), encode(team(3, 7)))
            bus.publish_team(team(0, next(seq)))
            time.sleep(0.1)
            drain()
        assert [m for m in heard[before:] if m.uav == 3] == [], "the guest's publication reached the bus"
        from_others = [key for key in got_by_guest if key != team_key(swarm, 3)]  # not its own, delivered locally
        assert from_others == [], "the guest received the swarm's publications"
        for token in tokens:
            token.undeclare()



@pytest.mark.network
def test_without_access_control_a_member_can_speak_for_another_uav(pki: dict[str, Identity]) -> None:
    """The control case of the test above: TLS alone authenticates, it does not authorise."""
    import zenoh

    port = free_tcp_port()
    swarm = sid()
    with SwarmBus(swarm, 0, config=secured("tls-peer.json5", pki["uav0"], listen=port)) as bus, \
            zenoh.open(secured("tls-peer.json5", pki["uav1"], connect=port)) as uav1:
        heard: list[TeamMessage] = []
        seq = iter(range(1, 10_000))

        def probe() -> bool:
            uav1.put(team_key(swarm, 2), encode(team(2, next(seq))))
            time.sleep(0.05)
            heard.extend(m for m, _ in bus.poll_team())
            return bool(heard)
        wait_until(probe, what="the spoofed publication (no ACL)")
        assert {m.uav for m in heard} == {2}
