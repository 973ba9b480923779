"""``swarmsearch relay`` is the fault relay of :mod:`sitl_bridge.tools.relay` on the command line:
it forwards datagrams between real loopback sockets and refuses bad addresses with exit 2."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_bridge.cli import main
from tests.harness.ports import free_udp_port
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.network


def test_bad_address_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["relay", "--listen", "nowhere", "--forward", "127.0.0.1:9"]) == 2
    assert "--listen: expected HOST:PORT, got 'nowhere'" in capsys.readouterr().err


def test_relay_command_forwards_and_counts(tmp_path: Path) -> None:
    listen_port, forward_port = free_udp_port(), free_udp_port()
    stats = tmp_path / "stats.json"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as far, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as near:
        far.bind(("127.0.0.1", forward_port))
        far.settimeout(0.2)
        proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "relay", "--listen", f"127.0.0.1:{listen_port}",
                                 "--forward", f"127.0.0.1:{forward_port}", "--duration", "60",
                                 "--stats-json", str(stats)], stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout is not None
            assert "link 0" in proc.stdout.readline()  # printed once its sockets are bound

            def delivered() -> bytes | None:
                near.sendto(b"hello", ("127.0.0.1", listen_port))
                try:
                    return far.recv(64)
                except TimeoutError:
                    return None

            assert wait_until(delivered, timeout_s=30, what="a datagram through the relay") == b"hello"
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    counters = json.loads(stats.read_text())["links"][0]["to_far"]
    assert counters["sent"] >= 1 and counters["received"] >= counters["sent"]
