"""The web page's server: static files, several pages at once, a port in use, and the live feed
from real zenoh sessions (world truth, team messages, malformed samples, a wrong swarm id)."""

from __future__ import annotations

import json
import re
import socket
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import pytest
from websockets.sync.client import connect

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.messages import (
    ObstacleTruth,
    TargetReport,
    TargetTruth,
    TeamMessage,
    VehicleTruth,
    WorldMessage,
    encode,
    team_key,
    world_key,
)
from sitl_bridge.cli import main
from sitl_bridge.swarm.watch import SwarmWatcher
from sitl_bridge.web.live import LivePage
from sitl_bridge.web.server import STATIC_DIR, PageServer, PortInUseError
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network


def _get(url: str) -> tuple[int, str, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status, response.headers.get("Content-Type", ""), response.read()
    except urllib.error.HTTPError as err:
        return err.code, "", b""


class PageClient:
    """A page's WebSocket, read on a thread into ``messages``."""

    def __init__(self, url: str) -> None:
        self.messages: list[dict[str, Any]] = []
        self._stack = ExitStack()
        self._ws = self._stack.enter_context(connect(url.replace("http://", "ws://") + "ws", open_timeout=10))
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for text in self._ws:
                self.messages.append(json.loads(text))
        except Exception:  # closed by the test or the server
            return

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [m for m in list(self.messages) if m["type"] == kind]

    def close(self) -> None:
        self._stack.close()
        self._thread.join(5)


def test_serves_the_page_its_script_and_the_vendored_three_but_nothing_outside() -> None:
    with PageServer("127.0.0.1", 0) as server:
        status, ctype, body = _get(server.url)
        assert status == 200 and ctype.startswith("text/html") and b'id="status"' in body
        status, ctype, app = _get(server.url + "app.js")
        assert status == 200 and ctype.startswith("text/javascript")
        for module in re.findall(rb"from '\./(vendor/[\w./-]+)'", app):  # every import the page makes is served
            status, ctype, _ = _get(server.url + module.decode())
            assert status == 200 and ctype.startswith("text/javascript"), module
        assert b"https://" not in app and b"http://" not in body  # nothing from the internet
        assert _get(server.url + "vendor/LICENSE")[0] == 200
        assert _get(server.url + "nothing.js")[0] == 404
        with socket.create_connection(("127.0.0.1", server.port), timeout=5) as raw:  # a path out of static/
            raw.sendall(b"GET /../server.py HTTP/1.1\r\nHost: x\r\n\r\n")
            assert raw.recv(200).startswith(b"HTTP/1.1 404")
    assert (STATIC_DIR / "vendor" / "three.module.js").is_file()


def test_several_pages_get_the_greeting_and_every_broadcast() -> None:
    hello = {"type": "hello", "mode": "live"}
    with PageServer("127.0.0.1", 0, greeting=lambda: [hello]) as server:
        pages = [PageClient(server.url) for _ in range(3)]
        try:
            wait_until(lambda: server.client_count == 3, 10, "three pages connected")
            server.broadcast({"type": "status", "n": 1})
            for page in pages:
                wait_until(lambda p=page: len(p.messages) == 2, 10, "the greeting and the broadcast")
                assert page.messages == [hello, {"type": "status", "n": 1}]
        finally:
            for page in pages:
                page.close()
        wait_until(lambda: server.client_count == 0, 10, "the pages to leave")


def test_a_port_in_use_is_a_clear_error_before_anything_starts(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"port {port} on 127.0.0.1 is already in use"):
            PageServer("127.0.0.1", port)
        assert main(["web", "--swarm-id", "demo", "--port", str(port), "--no-multicast-scouting"]) == 2
    out, err = capsys.readouterr()
    assert f"swarmsearch web: error: port {port} on 127.0.0.1 is already in use" in err
    assert "watch in a browser" not in out


def test_swarm_web_on_a_port_in_use_starts_no_process(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        rc = main(["swarm", "--scenario", "paper", "--web", "--port", str(port), "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    assert rc == 2 and f"swarmsearch swarm: error: port {port} on 127.0.0.1 is already in use" in err
    assert "swarm id" not in out and not (tmp_path / "run" / "world.jsonl").exists()  # no hub, no children


@contextmanager
def _bus_and_page(watch_id: str) -> Iterator[tuple[Any, LivePage]]:
    """A publisher session listening on loopback, and a live page whose watcher connects to it."""
    import zenoh

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    publisher = zenoh.open(zenoh_config(listen=[endpoint], multicast_scouting=False))
    watcher = SwarmWatcher(watch_id, config=zenoh_config(connect=[endpoint], multicast_scouting=False)).open()
    page = LivePage("127.0.0.1", 0).start(watcher, box_m=(140.0, 140.0, 30.0), clock_origin_s=100.0,
                                          endpoints=endpoint)
    try:
        yield publisher, page
    finally:
        page.close()
        watcher.close()
        publisher.close()


def _world(stamp_s: float) -> WorldMessage:
    return WorldMessage(stamp_s=stamp_s,
                        vehicles=(VehicleTruth(0, (10.0, 20.0, -20.0), (1.0, 0.0, 0.0)),),
                        obstacles=(ObstacleTruth((70.0, 60.0, -15.0), (0.0, 2.0, 0.0), 5.0),),
                        targets=(TargetTruth((130.0, 20.0, -15.0), True), TargetTruth((20.0, 130.0, -15.0), False)))


def test_live_page_gets_world_truth_and_team_knowledge_and_counts_malformed_worlds() -> None:
    with _bus_and_page("demo") as (publisher, page):
        client = PageClient(page.url)
        try:
            hello = wait_until(lambda: client.of_type("hello"), 10, "hello")[0]
            assert hello["swarm_id"] == "demo" and hello["box_m"] == [140.0, 140.0, 30.0]
            assert hello["world_key"] == "swarmsearch/demo/world" and hello["clock_origin_s"] == 100.0
            team = TeamMessage(0, 7, 101.0, (10.0, 20.0, -20.0), (1.0, 0.0, 0.0), "searching",
                               targets_found=(TargetReport((130.0, 20.0, -15.0)),))
            stamp = [101.0]

            def publish_and_see() -> list[dict[str, Any]]:
                publisher.put(team_key("demo", 0), encode(team))
                publisher.put(world_key("demo"), encode(_world(stamp[0])))
                publisher.put(world_key("demo"), b'{"schema": "swarmsearch.world/1", "stamp_s": "soon"}')
                stamp[0] += 0.1
                return [m for m in client.of_type("world") if "0" in m["team"] and m["dropped"]]

            update = wait_until(publish_and_see, 20, lambda: f"a world update with team 0 ({client.messages[-3:]})")[-1]
            assert update["world"]["targets"][0] == {"pos_ned_m": [130.0, 20.0, -15.0], "found": True}
            assert update["world"]["obstacles"][0]["vel_ned_m_s"] == [0.0, 2.0, 0.0]
            knows = update["team"]["0"]
            assert knows["status"] == "searching" and knows["targets_found"] == [[130.0, 20.0, -15.0]]
            assert sum(update["dropped"].values()) >= 1  # the malformed world was dropped and counted
            live = wait_until(lambda: [s for s in client.of_type("status") if s["state"] == "live"], 10, "live status")
            assert live[-1]["reason"] == "" and live[-1]["worlds_seen"] >= 1
        finally:
            client.close()


def test_a_wrong_swarm_id_leaves_the_page_waiting_and_says_why() -> None:
    with _bus_and_page("wrong-id") as (publisher, page):
        client = PageClient(page.url)
        try:
            def waiting_with_peer() -> list[dict[str, Any]]:
                publisher.put(world_key("demo"), encode(_world(101.0)))
                return [s for s in client.of_type("status") if "peer(s) connected" in s["reason"]]

            status = wait_until(waiting_with_peer, 20, lambda: f"a waiting status ({client.messages[-2:]})")[-1]
            assert status["state"] == "waiting"
            assert status["reason"].startswith("waiting for world truth on swarmsearch/wrong-id/world")
            assert "--swarm-id wrong-id" in status["reason"]
            assert client.of_type("world") == []
        finally:
            client.close()


def test_an_unreachable_endpoint_leaves_the_page_waiting_and_says_why() -> None:
    dead = f"tcp/127.0.0.1:{free_tcp_port()}"  # nothing listens there
    watcher = SwarmWatcher("demo", config=zenoh_config(connect=[dead], multicast_scouting=False)).open()
    page = LivePage("127.0.0.1", 0).start(watcher, endpoints=dead)
    try:
        client = PageClient(page.url)
        try:
            status = wait_until(lambda: client.of_type("status"), 10, "a status")[-1]
            assert status["state"] == "waiting"
            assert status["reason"].startswith("waiting for world truth on swarmsearch/demo/world")
            assert f"no zenoh peer or router connected at {dead}" in status["reason"]
        finally:
            client.close()
    finally:
        page.close()
        watcher.close()
