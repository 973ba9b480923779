"""An agent's autopilot link as a fuzz target, in its own process:
``python -m sitl_bridge.tools.fuzz.agent_target --url udpin://127.0.0.1:P``.

It opens a :class:`~sitl_bridge.links.pymavlink_link.PymavlinkLink` (the agent's receive path:
one UDP datagram at a time through pymavlink), waits for the vehicle, then every
``--interval`` seconds prints one JSON line: ``{"t", "received": {type: n}, "rejects": {...},
"link_alive", "reader_alive"}`` (``received`` counts accepted messages by type, cumulative).
A line ``fly`` on standard input flies the vehicle (:func:`fly_check`) and prints
``{"flight": {...}}``; end of input closes the link and exits 0.

Before flying it waits :data:`RESYNC_S`: an unsigned link believes whatever HEARTBEAT comes
from the vehicle's system id, so forged ones among the mutants (armed, another mode) hold
until the vehicle's next real heartbeat (1 Hz, and at once on a change). MAVLink 2 signing is
what stops that; the fuzz checks the link survives and recovers.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

from sitl_bridge.links.base import AutopilotLink, LinkError
from sitl_bridge.links.sequences import ensure_airborne

#: Seconds for the vehicle's real heartbeats to overwrite forged state before flying.
RESYNC_S = 2.5


def fly_check(link: AutopilotLink, altitude_m: float = 5.0, north_m: float = 5.0, timeout_s: float = 30.0
              ) -> dict[str, Any]:
    """Take off (unless airborne), fly north in OFFBOARD at 2 m/s for ``north_m`` metres,
    then Hold. Returns ``{"ok": bool, "moved_north_m": ..., "error": ...}``."""
    try:
        link.wait_healthy(timeout_s)
        ensure_airborne(link, altitude_m)
        link.start_offboard((0.0, 0.0, 0.0))
        start = float(link.telemetry().position_ned_m[0])
        link.set_velocity_ned(2.0, 0.0, 0.0)
        deadline = time.monotonic() + timeout_s
        while float(link.telemetry().position_ned_m[0]) - start < north_m:
            if time.monotonic() > deadline:
                raise LinkError(f"did not fly {north_m} m north within {timeout_s} s")
            time.sleep(0.05)
        moved = float(link.telemetry().position_ned_m[0]) - start
        link.hold()
        return {"ok": True, "moved_north_m": round(moved, 2), "mode_after": link.telemetry().flight_mode}
    except (LinkError, OSError) as exc:
        return {"ok": False, "error": str(exc)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--url", required=True)
    parser.add_argument("--interval", type=float, default=0.1)
    parser.add_argument("--connect-timeout", type=float, default=30.0)
    args = parser.parse_args(argv)
    from sitl_bridge.links.pymavlink_link import PymavlinkLink
    from sitl_bridge.mavlink.urls import parse_link_url

    link = PymavlinkLink(parse_link_url(args.url), system_id=1)
    out_lock = threading.Lock()
    stop = threading.Event()

    def emit(record: dict[str, Any]) -> None:
        with out_lock:
            print(json.dumps(record), flush=True)  # noqa: T201 - the parent reads these lines

    try:
        link.connect(args.connect_timeout)
        io = link._io
        assert io is not None

        def report() -> None:
            while not stop.wait(args.interval):
                emit({"t": time.monotonic(), "received": dict(io.received_types), "rejects": dict(io.rejects),
                      "link_alive": link.link_alive(), "reader_alive": io._thread.is_alive()})

        threading.Thread(target=report, name="fuzz-agent-report", daemon=True).start()
        for line in sys.stdin:
            if line.strip() == "fly":
                time.sleep(RESYNC_S)
                emit({"flight": fly_check(link)})
    finally:
        stop.set()
        link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
