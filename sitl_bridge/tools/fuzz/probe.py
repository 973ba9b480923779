"""A normal telemetry client in its own process: ``python -m sitl_bridge.tools.fuzz.probe --port P ...``.

It listens where vehicles send (udpin), reads each MAVLink 2 frame header and counts
HEARTBEAT and GLOBAL_POSITION_INT per system id; every ``--interval`` seconds it prints one
JSON line ``{"t": monotonic_s, "counts": {"<sysid>:<name>": n}, "heartbeats": {"<sysid>":
[arrival monotonic_s, ...]}}`` (counts cumulative, heartbeat times new since the last line).
It stops on SIGTERM or when its standard input closes. CLOCK_MONOTONIC is shared by the
processes of one machine, so the parent compares these times with its own.
"""

from __future__ import annotations

import argparse
import json
import select
import signal
import socket
import sys
import time
from collections import Counter
from typing import TextIO

HEARTBEAT, GLOBAL_POSITION_INT = 0, 33
NAMES = {HEARTBEAT: "HEARTBEAT", GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT"}


def count_frames(data: bytes, counts: Counter[str], heartbeats: dict[str, list[float]], now_s: float) -> None:
    """Count the HEARTBEAT / GLOBAL_POSITION_INT frames of one datagram (well-formed input)."""
    pos = 0
    while pos + 12 <= len(data):
        if data[pos] != 0xFD:
            return
        length, flags = data[pos + 1], data[pos + 2]
        sysid = data[pos + 5]
        msgid = data[pos + 7] | (data[pos + 8] << 8) | (data[pos + 9] << 16)
        name = NAMES.get(msgid)
        if name is not None:
            counts[f"{sysid}:{name}"] += 1
            if msgid == HEARTBEAT:
                heartbeats.setdefault(str(sysid), []).append(now_s)
        pos += 12 + length + (13 if flags & 1 else 0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--port", type=int, action="append", required=True, help="UDP port to listen on")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--interval", type=float, default=0.1)
    args = parser.parse_args(argv)
    socks = []
    for port in args.port:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind((args.host, port))
        sock.setblocking(False)
        socks.append(sock)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    counts: Counter[str] = Counter()
    heartbeats: dict[str, list[float]] = {}
    next_report = time.monotonic()
    watched: list[socket.socket | TextIO] = [*socks, sys.stdin]
    while not stop:
        readable, _, _ = select.select(watched, [], [], max(0.0, next_report - time.monotonic()))
        now = time.monotonic()
        for ready in readable:
            if not isinstance(ready, socket.socket):  # sys.stdin: its end asks the probe to stop
                if not sys.stdin.readline():
                    stop.append(True)
                continue
            for _ in range(256):
                try:
                    data = ready.recv(65535)
                except BlockingIOError:
                    break
                count_frames(data, counts, heartbeats, now)
        if now >= next_report:
            print(json.dumps({"t": now, "counts": dict(counts), "heartbeats": heartbeats}), flush=True)  # noqa: T201
            heartbeats = {}
            next_report = now + args.interval
    for sock in socks:
        sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
