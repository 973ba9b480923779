"""``swarmsearch web``: a live 3D page of a flying swarm in the browser, from its zenoh topics."""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import time

HELP = "live 3D view of a swarm in the browser (world truth and team messages over zenoh)"
DESCRIPTION = """Serve a web page that shows a flying swarm live in 3D: the scenario box, obstacles (moving
ones with their tracks), targets (found / not found), each UAV with its trail, status and
what it knows (its team message), failed UAVs and the clock, from the world truth
swarmsearch/<ID>/world and the team messages swarmsearch/<ID>/uav/*/team. Read-only: it
publishes nothing on the bus. Several browsers may watch at once. It binds loopback unless
--host says otherwise; the page loads nothing from the internet.

`swarmsearch swarm --web` starts the same page beside the swarm; `swarmsearch replay RUN`
plays a finished run on it.

examples:
  swarmsearch web --swarm-id swarm-1a2b3c --zenoh-connect tcp/127.0.0.1:40123 --scenario paper
  swarmsearch web --swarm-id field1 --zenoh-connect tcp/10.0.0.1:7447 --port 8080"""

log = logging.getLogger(__name__)


def add_page_arguments(parser: argparse.ArgumentParser) -> None:
    """--host and --port of the page's server (shared with ``swarmsearch replay``)."""
    from sitl_bridge.web.address import DEFAULT_HOST, DEFAULT_PORT

    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"TCP port of the page (default {DEFAULT_PORT}; 0 picks a free one)")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address to bind (default {DEFAULT_HOST}: this machine only)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.zenoh_options import add_zenoh_arguments

    parser.add_argument("--swarm-id", required=True, help="the swarm to watch (key prefix swarmsearch/<ID>/)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or .toml: the page draws its box (default: what the world spans)")
    add_page_arguments(parser)
    add_zenoh_arguments(parser)


def _stop_on_sigterm(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def serve_until_stopped(url: str, duration_s: float | None) -> None:
    """Print the page's address and wait for Ctrl-C, SIGTERM (what a service manager or
    ``kill`` sends; the caller's ``with`` blocks then close the page and the zenoh session as
    on Ctrl-C) or ``duration_s``. The previous SIGTERM handler is restored afterwards."""
    print(f"swarmsearch: watch in a browser: {url}", flush=True)  # noqa: T201
    end = time.monotonic() + duration_s if duration_s is not None else None
    previous = signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        with contextlib.suppress(KeyboardInterrupt):
            while end is None or time.monotonic() < end:
                time.sleep(0.2 if end is None else max(0.0, min(0.2, end - time.monotonic())))
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.bus.topics import validate_swarm_id
    from sitl_bridge.commands.zenoh_options import describe_zenoh_args, zenoh_config_from_args
    from sitl_bridge.swarm.watch import SwarmWatcher
    from sitl_bridge.web.live import LivePage
    from sitl_bridge.web.scenario_box import scenario_box_m

    validate_swarm_id(args.swarm_id)
    box = scenario_box_m(args.scenario)
    page = LivePage(args.host, args.port)  # a port in use fails here, before zenoh opens
    try:
        with SwarmWatcher(args.swarm_id, config=zenoh_config_from_args(args)) as watcher:
            page.start(watcher, box_m=box, endpoints=", ".join(args.zenoh_connect) or describe_zenoh_args(args))
            serve_until_stopped(page.url, args.duration)
    finally:
        page.close()
    return 0
