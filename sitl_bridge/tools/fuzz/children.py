"""The processes of a fuzz run: the simulated autopilot server and JSON-line reporting children
(telemetry probe, agent link), each stopped for sure; and the telemetry rates they report."""

from __future__ import annotations

import json
import logging
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sitl_bridge.swarm.argv import sitl_argv
from sitl_bridge.swarm.ports import free_udp_block
from sitl_bridge.swarm.processes import python_module_argv

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
_PORTS = random.SystemRandom()  # port picking only; the fuzz itself is seeded


def _terminate(proc: subprocess.Popen, timeout_s: float) -> None:
    """SIGTERM, then SIGKILL if it has not exited within ``timeout_s``; waits for the exit."""
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)


def free_udp_ports(n: int) -> int:
    """A base port b with b..b+n-1 all free on 127.0.0.1 right now (PX4's i-th port layout)."""
    return free_udp_block(n, "127.0.0.1", rng=_PORTS)


class JsonChild:
    """A child process printing one JSON object per line; lines are collected on a thread."""

    def __init__(self, name: str, argv: list[str], log_path: Path) -> None:
        self.name = name
        self.records: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.proc = subprocess.Popen([sys.executable, *argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._log, cwd=REPO_ROOT, env=env, text=True)
        self._reader = threading.Thread(target=self._read, name=f"fuzz-{name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                record = json.loads(line)
            except ValueError:
                continue
            with self._lock:
                self.records.append(record)

    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.records)

    def wait_for(self, predicate: Callable[[dict[str, Any]], bool], timeout_s: float, what: str) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            records = self.snapshot()
            for record in records[seen:]:
                if predicate(record):
                    return record
            seen = len(records)
            if self.proc.poll() is not None and seen == len(self.snapshot()):
                raise RuntimeError(f"{self.name} exited with {self.proc.returncode} waiting for {what}")
            time.sleep(0.05)
        raise TimeoutError(f"{self.name}: no {what} within {timeout_s} s")

    def send_line(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int:
        """Close its input (it exits), SIGTERM then SIGKILL if it does not; its exit code."""
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()
                self.proc.wait(timeout=timeout_s)
            except (subprocess.TimeoutExpired, OSError):
                _terminate(self.proc, timeout_s)
        self._reader.join(timeout=2.0)
        self._log.close()
        return int(self.proc.returncode)


class SitlProcess:
    """``swarmsearch sitl`` with ``n`` vehicles binding ``bind_base..`` and sending to
    ``target_base..`` on loopback, writing its statistics at exit."""

    def __init__(self, n: int, bind_base: int, target_base: int, workdir: Path, speed: float = 1.0) -> None:
        self.stats_path = workdir / "sitl-stats.json"
        self._log = open(workdir / "sitl.log", "wb")  # noqa: SIM115 - closed in stop()
        argv = python_module_argv(sitl_argv(
            scenario="paper", vehicles=n, no_obstacles=True, speed=speed, ready_after=0.5, bind_host="127.0.0.1",
            bind_base_port=bind_base, gcs_bind_base_port=0, target_host="127.0.0.1", base_port=target_base,
            stats_json=self.stats_path), verbose=1)
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO_ROOT)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 15.0) -> tuple[int, dict[str, Any]]:
        """SIGTERM (a clean stop writes the statistics); the exit code and the statistics."""
        if self.proc.poll() is None:
            _terminate(self.proc, timeout_s)
        self._log.close()
        stats = json.loads(self.stats_path.read_text()) if self.stats_path.is_file() else {}
        return int(self.proc.returncode), stats


def count_rate_hz(records: list[dict[str, Any]], field: str, key: str, t0: float, t1: float) -> float | None:
    """The rate of cumulative counter ``records[i][field][key]`` between times t0 and t1
    (the first record at or after each), in events per second."""
    inside = [r for r in records if field in r and t0 <= r["t"] <= t1]
    if len(inside) < 2 or inside[-1]["t"] - inside[0]["t"] <= 0:
        return None
    first, last = inside[0], inside[-1]
    return (last[field].get(key, 0) - first[field].get(key, 0)) / (last["t"] - first["t"])


def heartbeat_rate_hz(records: list[dict[str, Any]], sysid: int, t0: float, t1: float) -> float | None:
    """Heartbeats per second of ``sysid`` from their arrival times in [t0, t1]: (n - 1) / span,
    exact for a periodic stream however the window falls."""
    times = sorted(t for r in records for t in r.get("heartbeats", {}).get(str(sysid), []) if t0 <= t <= t1)
    if len(times) < 2 or times[-1] <= times[0]:
        return None
    return (len(times) - 1) / (times[-1] - times[0])
