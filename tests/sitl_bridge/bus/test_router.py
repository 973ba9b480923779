"""``swarmsearch router`` is zenoh's own router: two clients that only know the router's
address exchange swarm messages through it; the shipped JSON5 examples load."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
import zenoh

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.commands.router import router_config
from tests.harness.ports import free_tcp_port
from tests.harness.swarm_harness import REPO, kill_tree, start, swarm_cli
from tests.harness.waiting import wait_until

CONFIGS = REPO / "sitl_bridge" / "configs"


def test_shipped_configs_load_and_say_router_and_client() -> None:
    router = zenoh_config(CONFIGS / "router.json5")
    assert json.loads(router.get_json("mode")) == "router"
    assert json.loads(router.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]
    client = zenoh_config(CONFIGS / "agent-via-router.json5", connect=["tcp/10.9.9.9:7447"])
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/10.9.9.9:7447"]  # --zenoh-connect wins


def test_router_config_is_router_mode_with_the_given_endpoint() -> None:
    conf = router_config(None, ["tcp/127.0.0.1:7999"], [], False)
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


@pytest.mark.network
@pytest.mark.timeout(60)
def test_two_clients_talk_through_the_router(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = start(swarm_cli("-v", "router", "--listen", endpoint), tmp_path / "router.out")
    sessions = []
    try:
        wait_until(lambda: "listening" in (tmp_path / "router.out").read_text(), 30, "the router")
        got: list[bytes] = []
        for _ in range(2):
            sessions.append(zenoh.open(zenoh_config(CONFIGS / "agent-via-router.json5", connect=[endpoint])))
        sub = sessions[1].declare_subscriber("swarmsearch/t/uav/*/team", lambda s: got.append(s.payload.to_bytes()))
        assert sessions[0].info.routers_zid() and sessions[1].info.routers_zid()
        assert sessions[0].info.peers_zid() == []  # clients: no direct link between them
        wait_until(lambda: sessions[0].put("swarmsearch/t/uav/0/team", b"hello") or got, 10.0,
                   "the client's put to reach the other client through the router", interval_s=0.1)
        assert got[0] == b"hello"
        sub.undeclare()
        router.send_signal(signal.SIGINT)
        assert router.wait(20) == 0
    finally:
        for s in sessions:
            s.close()
        if router.poll() is None:
            kill_tree(router)
