"""``swarmsearch relay``: a seeded lossy, jittery UDP relay between a vehicle and its client."""

from __future__ import annotations

import argparse

HELP = "relay MAVLink UDP links with seeded packet loss and jitter (fault testing)"
DESCRIPTION = """Relay N UDP links on consecutive ports with seeded packet loss, delay and jitter, as
the fault tests do: point the simulator's --base-port at --listen and the agent at --forward. The
counters (datagrams in, dropped, delivered, per link and direction) are logged at exit and written
to --stats-json.

examples:
  swarmsearch relay --listen 127.0.0.1:24540 --forward 127.0.0.1:14540 --links 4 --loss 0.2 --jitter-ms 30
  swarmsearch sitl --scenario paper --base-port 24540 &
  swarmsearch agent --uav 0 --scenario paper       # listens on 14540, behind the relay"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.tools.relay import add_arguments as relay_arguments

    relay_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.tools.relay import run as relay_run

    return relay_run(args)
