"""The lossy relay on its own: the fault model's statistics, real UDP both ways through it,
seeded repeatability, and the ``python -m sitl_bridge.tools.relay`` command line."""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from sitl_bridge.tools.relay import FaultModel, LossyRelay
from tests.harness.ports import free_udp_block
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.timeout(120)


def test_fault_model_matches_netem_loss_20_delay_50_50() -> None:
    model = FaultModel(loss=0.2, jitter_ms=50.0)
    rng = np.random.default_rng(3)
    draws = [model.draw(rng) for _ in range(20_000)]
    kept = np.array([d for d in draws if d is not None])
    assert abs(1 - len(kept) / len(draws) - 0.2) < 0.015
    assert kept.min() >= 0.0 and kept.max() <= 0.100
    assert abs(kept.mean() - 0.050) < 0.002
    assert abs(np.quantile(kept, 0.25) - 0.025) < 0.003  # uniform on [0, 100 ms]
    again = [FaultModel(loss=0.2, jitter_ms=50.0).draw(r) for r in [np.random.default_rng(3)] for _ in range(50)]
    assert again == draws[:50]  # seeded: the same decisions


def test_fault_model_normal_jitter_and_validation() -> None:
    model = FaultModel(loss=0.0, jitter_ms=20.0, delay_ms=50.0, dist="normal")
    rng = np.random.default_rng(0)
    kept = np.array([model.draw(rng) for _ in range(20_000)])
    assert abs(kept.mean() - 0.050) < 0.001 and abs(kept.std() - 0.020) < 0.001
    for bad in ({"loss": 1.5}, {"jitter_ms": -1.0}, {"dist": "pareto"}, {"delay_ms": -3.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            FaultModel(**bad)


def _sock(port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.settimeout(0.5)
    return s


class _Echo(threading.Thread):
    """The agent side: records what arrives (sequence number, transit seconds), answers it."""

    def __init__(self, sock: socket.socket, answer: bool = True) -> None:
        super().__init__(daemon=True)
        self.sock, self.answer, self.got, self.delays = sock, answer, [], []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(64)
            except TimeoutError:
                continue
            seq, sent_at = struct.unpack(">Id", data)
            self.got.append(seq)
            self.delays.append(time.monotonic() - sent_at)
            if self.answer:
                self.sock.sendto(data, addr)


def _settled(relay: LossyRelay, what: str, expected: int) -> None:
    """Wait until the relay has received ``expected`` datagrams in direction ``what`` and sent
    every one it kept (its delay queue is empty)."""
    wait_until(lambda: relay.stats()["links"][0][what]["received"] >= expected and not relay._queue, 10.0,
               lambda: f"the relay's {what} to settle at {expected} received ({relay.stats()['links'][0][what]})")


@pytest.mark.network
def test_relay_drops_delays_and_answers_back_over_real_udp() -> None:
    far_port = free_udp_block(1, "127.0.0.1")
    agent, server = _sock(far_port), _sock()
    relay = LossyRelay(("127.0.0.1", 0), ("127.0.0.1", far_port), FaultModel(loss=0.2, jitter_ms=50.0), seed=7)
    thread, echo, back = threading.Thread(target=relay.serve, daemon=True), _Echo(agent), _Echo(server, answer=False)
    for t in (thread, echo, back):
        t.start()
    try:
        listen = relay.listen_addresses[0]
        n = 1500
        for i in range(n):
            server.sendto(struct.pack(">Id", i, time.monotonic()), listen)
            if i % 20 == 19:
                time.sleep(0.005)  # about 4000 datagrams/s: far from full socket buffers
        _settled(relay, "to_far", n)
        sent_far = relay.stats()["links"][0]["to_far"]["sent"]
        _settled(relay, "to_near", sent_far)
        sent_near = relay.stats()["links"][0]["to_near"]["sent"]
        wait_until(lambda: len(back.got) >= sent_near, 10.0, f"the server's reader to get the {sent_near} answers")
    finally:
        relay.stop()
        echo.stop.set()
        back.stop.set()
        for t in (thread, echo, back):
            t.join(5)
        stats = relay.stats()["links"][0]
        relay.close()
        agent.close()
        server.close()
    assert not thread.is_alive()
    got, far, near = echo.got, stats["to_far"], stats["to_near"]
    assert far["received"] == n
    assert far["sent"] == len(got) == n - far["dropped"]
    assert 0.15 < far["dropped"] / n < 0.25
    assert len(set(got)) == len(got)  # nothing duplicated
    assert got != sorted(got)  # jitter reorders, as netem does
    assert abs(far["mean_delay_ms"] - 50.0) < 6.0  # what the model drew
    assert np.median(echo.delays) > 0.03  # and what the datagrams felt (plus scheduling)
    assert near["received"] == len(got)
    assert len(back.got) == near["sent"] == len(got) - near["dropped"]
    assert 0.15 < near["dropped"] / near["received"] < 0.25


@pytest.mark.network
def test_relay_command_line_runs_and_refuses_bad_arguments(tmp_path) -> None:
    base = free_udp_block(4, "127.0.0.1")
    stats = tmp_path / "relay.json"
    done = subprocess.run([sys.executable, "-m", "sitl_bridge.tools.relay", "--listen", f"127.0.0.1:{base}",
                           "--forward", f"127.0.0.1:{base + 2}", "--links", "2", "--loss", "0.2", "--jitter-ms", "50",
                           "--seed", "1", "--duration", "0.5", "--stats-json", str(stats)],
                          check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith(f"relay: link 0 127.0.0.1:{base} -> 127.0.0.1:{base + 2} loss 0.2 delay 50 ms")
    assert lines[1].startswith(f"relay: link 1 127.0.0.1:{base + 1} -> 127.0.0.1:{base + 3}")
    assert stats.exists() and '"loss": 0.2' in stats.read_text()
    bad = subprocess.run([sys.executable, "-m", "sitl_bridge.tools.relay", "--listen", "nowhere",
                          "--forward", "127.0.0.1:1"], check=False, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert bad.stderr.strip() == "relay: error: --listen: expected HOST:PORT, got 'nowhere'"
