"""``swarmsearch router``: a zenoh router (zenoh's own router mode) for a multi-host swarm."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading
from pathlib import Path

HELP = "run a zenoh router so agents on several machines share one swarm bus"
DESCRIPTION = """Run a zenoh router: zenoh's own router mode (the session opens with mode "router"), the
same thing zenohd does, in this process. Agents, the simulator and viewers on other machines
connect to it with --zenoh-connect tcp/HOST:7447 (or the shipped
sitl_bridge/configs/agent-via-router.json5), and it routes every swarmsearch/... key between
them; no home-made relay. A JSON5 file (--zenoh-config, e.g. the shipped
sitl_bridge/configs/router.json5) gives TLS, access control and more; --zenoh-listen overrides
its endpoints (default tcp/0.0.0.0:7447 when no file is given). The router's older spellings
--config, --listen and --connect still work. Runs until Ctrl-C / SIGTERM (or --duration).

examples:
  swarmsearch router
  swarmsearch router --zenoh-listen tcp/10.0.0.1:7447
  swarmsearch router --zenoh-config sitl_bridge/configs/router.json5"""

log = logging.getLogger(__name__)
DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.zenoh_options import add_zenoh_arguments

    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    add_zenoh_arguments(parser, router=True)  # without --zenoh-listen: DEFAULT_LISTEN unless the file sets one


def router_config(config_file: str | Path | None, listen: list[str], connect: list[str], multicast: bool):
    """A ``zenoh.Config`` in router mode (BusError names a bad file or endpoint)."""
    import zenoh

    from sitl_bridge.bus.config import BusError, first_line, zenoh_config

    conf = zenoh_config(config_file, connect=connect, multicast_scouting=multicast)
    try:
        conf.insert_json5("mode", json.dumps("router"))
        if listen or config_file is None:
            conf.insert_json5("listen/endpoints", json.dumps(listen or [DEFAULT_LISTEN]))
    except zenoh.ZError as exc:
        raise BusError(f"zenoh router config: {first_line(exc)}") from None
    return conf


def run(args: argparse.Namespace) -> int:
    import zenoh

    from sitl_bridge.bus.config import BusError, first_line

    conf = router_config(args.zenoh_config, args.zenoh_listen, args.zenoh_connect, args.zenoh_multicast_scouting)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        raise BusError(f"cannot start the zenoh router: {first_line(exc)}") from None
    try:
        endpoints = args.zenoh_listen or ([DEFAULT_LISTEN] if args.zenoh_config is None else ["(from the config file)"])
        print(f"swarmsearch router: zenoh router {session.zid()} listening on {', '.join(endpoints)}",  # noqa: T201
              flush=True)
        stop.wait(args.duration)
        log.info("router stopping; peers seen at the end: %d, routers: %d",
                 len(session.info.peers_zid()), len(session.info.routers_zid()))
    finally:
        session.close()
    return 0
