"""``swarmsearch bench sitl``: can one core fly N simulated autopilots in real time?

The server runs as its own process (``python -m sitl_bridge sitl``), pinned to one CPU when
the machine has more than one; this process is its clients, pinned to another CPU: it
holds one UDP socket per vehicle on the vehicle's target port (so every message really
goes out and is received), counts the GLOBAL_POSITION_INT frames each vehicle delivers,
and measures command latency as the round trip of COMMAND_LONG (SET_MESSAGE_INTERVAL of an
off stream, a no-op) to its COMMAND_ACK, a few per second spread over the vehicles.

Reported (JSON keys): ``vehicles``; ``real_time_factor`` (simulated seconds per wall
second, from the server); ``position_rate_hz_min`` (the slowest vehicle's received
GLOBAL_POSITION_INT per wall second over the measuring window, after a warm-up);
``cpu_fraction_per_vehicle`` (server CPU seconds / wall seconds / N) and
``cpu_fraction_total``; ``command_latency_ms_p50`` / ``_p99``; with ``--sweep``, each N
tried and ``max_vehicles_real_time``, the largest N with real_time_factor >= 0.99 and
position_rate_hz_min >= 49.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import selectors
import socket
import statistics
import struct
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from sitl_bridge.swarm.argv import sitl_argv
from sitl_bridge.swarm.processes import python_module_argv

HELP = "N simulated autopilots on one core: real-time factor, position rate, CPU per vehicle, latency"
DESCRIPTION = """Run the simulated-autopilot server on one core with N vehicles and real UDP clients.

examples:
  swarmsearch bench sitl --vehicles 64 --json
  swarmsearch bench sitl --sweep --json          # also find the largest N that holds real time
  swarmsearch bench sitl --vehicles 32 --tlog    # with a tlog per vehicle"""

REAL_TIME_FACTOR_MIN, POSITION_RATE_MIN_HZ = 0.99, 49.0
SWEEP = (64, 96, 128, 160, 192, 224, 250)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicles", type=int, default=64, help="number of vehicles (default 64)")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured wall seconds (default 10)")
    parser.add_argument("--warmup", type=float, default=2.0, help="wall seconds before measuring (default 2)")
    parser.add_argument("--scenario", default="large",
                        help="scenario the vehicles live in (default large: room for 250 start spots)")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="server ticks per second (default 100)")
    parser.add_argument("--tlog", action="store_true", help="write a tlog per vehicle (to a temporary folder)")
    parser.add_argument("--sweep", action="store_true",
                        help=f"also try N in {list(SWEEP)} up to the first that misses real time")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _bind_contiguous(n: int) -> tuple[int, list[socket.socket]]:
    """n UDP sockets on consecutive free ports of 127.0.0.1: (first port, sockets)."""
    for base in range(20000, 60000 - n, 997):
        socks: list[socket.socket] = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                s.bind(("127.0.0.1", base + i))
                s.setblocking(False)
            return base, socks
        except OSError:
            for s in socks:
                s.close()
    raise OSError(f"no {n} consecutive free UDP ports on 127.0.0.1")


def _frames(data: bytes):
    """(msgid, offset) of each MAVLink 2 frame in a datagram (the server sends only v2)."""
    pos, end = 0, len(data)
    while pos + 10 <= end and data[pos] == 0xFD:
        length = data[pos + 1] + 12 + (13 if data[pos + 2] & 1 else 0)
        yield data[pos + 7] | (data[pos + 8] << 8) | (data[pos + 9] << 16), pos
        pos += length


class _Clients:
    """The N client sockets: counts position frames, sends commands, times the acks."""

    def __init__(self, socks: list[socket.socket]) -> None:
        from pymavlink.dialects.v20 import common as mavlink

        self.socks = socks
        self.selector = selectors.DefaultSelector()
        for i, s in enumerate(socks):
            self.selector.register(s, selectors.EVENT_READ, i)
        self.peers: list[tuple[str, int] | None] = [None] * len(socks)
        self.position_counts = [0] * len(socks)
        self.counting = False
        self.pending: dict[int, float] = {}
        self.latencies_s: list[float] = []
        self._mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._mavlink = mavlink
        self._position_msgid = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        self._ack_msgid = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
        self._probe_command = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL  # of VFR_HUD, an off stream: a no-op

    def pump(self, timeout_s: float) -> None:
        for key, _ in self.selector.select(timeout_s):
            i = key.data
            while True:
                try:
                    data, addr = key.fileobj.recvfrom(65535)  # type: ignore[union-attr]
                except BlockingIOError:
                    break
                self.peers[i] = addr
                for msgid, pos in _frames(data):
                    if msgid == self._position_msgid and self.counting:
                        self.position_counts[i] += 1
                    elif msgid == self._ack_msgid and i in self.pending:
                        command = struct.unpack_from("<H", data, pos + 10)[0]
                        if command == self._probe_command:
                            self.latencies_s.append(time.perf_counter() - self.pending.pop(i))

    def send_command(self, i: int) -> None:
        peer = self.peers[i]
        if peer is None or i in self.pending:
            return
        msg = self._mavlink.MAVLink_command_long_message(i + 1, 1, self._probe_command, 0,
                                                         self._mavlink.MAVLINK_MSG_ID_VFR_HUD, -1, 0, 0, 0, 0, 0)
        frame = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        self.pending[i] = time.perf_counter()
        self.socks[i].sendto(frame, peer)

    def close(self) -> None:
        self.selector.close()
        for s in self.socks:
            s.close()


def _pin(pid: int, cpu: int) -> bool:
    if not hasattr(os, "sched_setaffinity") or (os.cpu_count() or 1) < 2:
        return False
    os.sched_setaffinity(pid, {cpu})
    return True


def bench_once(n: int, seconds: float, warmup: float, scenario: str, rate_hz: float,
               tlog: bool) -> dict[str, Any]:
    """One run with n vehicles; returns the figures (see the module docstring)."""
    base, socks = _bind_contiguous(n)
    clients = _Clients(socks)
    with tempfile.TemporaryDirectory(prefix="swarmsearch-bench-sitl-") as tmp:
        stats_path = Path(tmp) / "stats.json"
        cmd = python_module_argv(sitl_argv(
            scenario=scenario, vehicles=n, bind_host="127.0.0.1", bind_base_port=0, base_port=base,
            rate_hz=rate_hz, duration=warmup + seconds + 0.5, stats_json=stats_path,
            tlog_dir=Path(tmp) / "tlogs" if tlog else None), verbose=0)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        own_cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        pinned = _pin(proc.pid, 0)
        _pin(0, 1)
        try:
            start = time.monotonic()
            while time.monotonic() - start < warmup:
                clients.pump(0.01)
            clients.counting = True
            t0 = time.monotonic()
            next_cmd, k = t0, 0
            while time.monotonic() - t0 < seconds:
                if time.monotonic() >= next_cmd:
                    clients.send_command(k % n)
                    k += 1
                    next_cmd += 0.05
                clients.pump(0.005)
            window_s = time.monotonic() - t0
            clients.counting = False
            rc = proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            clients.close()
            if own_cpus is not None:
                os.sched_setaffinity(0, own_cpus)
        if rc != 0 or not stats_path.exists():
            stderr = proc.stderr.read().decode() if proc.stderr is not None else ""  # a pipe (Popen above)
            raise RuntimeError(f"sitl server failed (exit {rc}): {stderr[-2000:]}")
        stats = json.loads(stats_path.read_text())
    lat_ms = sorted(x * 1000.0 for x in clients.latencies_s)
    cpu_total = stats["cpu_time_s"] / stats["wall_time_s"]
    return {
        "vehicles": n,
        "real_time_factor": round(stats["real_time_factor"], 4),
        "position_rate_hz_min": round(min(clients.position_counts) / window_s, 2),
        "position_rate_hz_mean": round(statistics.fmean(clients.position_counts) / window_s, 2),
        "cpu_fraction_per_vehicle": round(cpu_total / n, 5),
        "cpu_fraction_total": round(cpu_total, 4),
        "command_latency_ms_p50": round(lat_ms[len(lat_ms) // 2], 3) if lat_ms else None,
        "command_latency_ms_p99": round(lat_ms[min(len(lat_ms) - 1, int(len(lat_ms) * 0.99))], 3)
        if lat_ms else None,
        "command_samples": len(lat_ms),
        "lag_resets": stats["lag_resets"],
        "server_pinned_to_one_cpu": pinned,
        "tlog": tlog,
    }


def holds_real_time(result: dict[str, Any]) -> bool:
    return (result["real_time_factor"] >= REAL_TIME_FACTOR_MIN
            and result["position_rate_hz_min"] >= POSITION_RATE_MIN_HZ)


def run(args: argparse.Namespace) -> int:
    if not 1 <= args.vehicles <= 250 or args.seconds <= 0:
        raise ValueError("--vehicles must be in [1, 250] and --seconds > 0")
    result = bench_once(args.vehicles, args.seconds, args.warmup, args.scenario, args.rate_hz, args.tlog)
    result["holds_real_time"] = holds_real_time(result)
    if args.sweep:
        tried = []
        for n in SWEEP:
            r = result if n == args.vehicles else bench_once(n, args.seconds, args.warmup, args.scenario,
                                                            args.rate_hz, args.tlog)
            r["holds_real_time"] = holds_real_time(r)
            tried.append({k: r[k] for k in ("vehicles", "real_time_factor", "position_rate_hz_min",
                                            "cpu_fraction_total", "holds_real_time")})
            if not r["holds_real_time"]:
                break
        result["sweep"] = tried
        held = [t["vehicles"] for t in tried if t["holds_real_time"]]
        result["max_vehicles_real_time"] = max(held) if held else None
    result.update(seconds=args.seconds, rate_hz=args.rate_hz, scenario=args.scenario,
                  machine={"cpus": os.cpu_count(), "python": platform.python_version(),
                           "processor": platform.processor() or platform.machine()})
    if args.json:
        print(json.dumps(result))  # noqa: T201
    else:
        for key, value in result.items():
            print(f"{key:28s} {value}")  # noqa: T201
    return 0
