"""``swarmsearch view``: a live terminal view of a flying swarm from its zenoh topics."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path

HELP = "live terminal view of a swarm (ASCII map and team table) from its zenoh topics"
DESCRIPTION = """Show a flying swarm in the terminal: a top-down ASCII map of the space (UAVs, obstacles,
targets found and not found) and a table of the UAVs (status, position, speed, targets
known), from the world truth swarmsearch/<ID>/world and the team messages
swarmsearch/<ID>/uav/*/team. Read-only: it publishes nothing and is not a peer of the team.

`swarmsearch swarm` prints the command to watch its run (it names the zenoh endpoint to
connect to); against a swarm on zenoh's default multicast scouting no endpoint is needed.

examples:
  swarmsearch view --swarm-id swarm-1a2b3c --zenoh-connect tcp/127.0.0.1:40123
  swarmsearch view --swarm-id field1 --zenoh-connect tcp/10.0.0.1:7447 --scenario paper
  swarmsearch view --swarm-id swarm-1a2b3c --zenoh-connect tcp/127.0.0.1:40123 --once"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.zenoh_options import add_zenoh_arguments

    parser.add_argument("--swarm-id", required=True, help="the swarm to watch (key prefix swarmsearch/<ID>/)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or .toml: the map shows its box (default: what the world spans)")
    parser.add_argument("--once", action="store_true", help="print one frame once the world truth arrives, then exit")
    parser.add_argument("--wait-s", type=float, default=15.0,
                        help="with --once: give up (exit 1) after this many seconds without world truth")
    parser.add_argument("--record", type=Path, default=None,
                        help="also append every world-truth message to this JSON-lines file (as swarm's world.jsonl)")
    parser.add_argument("--quiet", action="store_true", help="draw nothing (with --record: only record)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    parser.add_argument("--refresh-s", type=float, default=0.5, help="seconds between frames (default 0.5)")
    parser.add_argument("--width", type=int, default=60, help="map width in characters (default 60)")
    parser.add_argument("--height", type=int, default=30, help="map height in characters (default 30)")
    add_zenoh_arguments(parser)


def _space_m(scenario_name: str | None) -> tuple[float, float] | None:
    if scenario_name is None:
        return None
    from sim.scenario import load_scenario

    sc = load_scenario(scenario_name)
    return sc.space.size[0] * sc.space.meters_per_unit, sc.space.size[1] * sc.space.meters_per_unit


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.commands.zenoh_options import zenoh_config_from_args
    from sitl_bridge.swarm.asciimap import render_frame
    from sitl_bridge.swarm.watch import SwarmWatcher, WorldRecorder

    # Ctrl-C / SIGINT ends the view even when it was started with SIGINT ignored (a background job
    # of a shell without job control inherits SIG_IGN, and Python then leaves SIGINT ignored):
    # the agents and the server install their own handlers for the same reason.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if args.width < 10 or args.height < 5:
        raise ValueError(f"--width/--height must be at least 10 x 5, got {args.width} x {args.height}")
    space = _space_m(args.scenario)
    config = zenoh_config_from_args(args)
    recorder = WorldRecorder(args.record, append=True) if args.record is not None else None
    try:
        with SwarmWatcher(args.swarm_id, config=config, on_world=recorder) as watcher:
            return _show(args, watcher, space, render_frame)
    finally:
        if recorder is not None:
            recorder.close()


def _show(args: argparse.Namespace, watcher, space, render_frame) -> int:
    """--once: one frame; else a frame every --refresh-s until Ctrl-C or --duration."""
    if args.once:
        deadline = time.monotonic() + args.wait_s
        while watcher.snapshot().world is None:
            if time.monotonic() > deadline:
                print(f"swarmsearch view: no world truth on swarmsearch/{args.swarm_id}/world within "  # noqa: T201
                      f"{args.wait_s:g} s (is the simulator running with --swarm-id {args.swarm_id}, and "
                      "can this machine reach its zenoh endpoint?)", file=sys.stderr)
                return 1
            time.sleep(0.05)
        time.sleep(min(1.0, args.refresh_s * 2))  # let team messages arrive too
        print(render_frame(watcher.snapshot(), args.swarm_id, space, args.width, args.height))  # noqa: T201
        return 0
    end = time.monotonic() + args.duration if args.duration is not None else None
    try:
        while end is None or time.monotonic() < end:
            if not args.quiet:
                frame = render_frame(watcher.snapshot(), args.swarm_id, space, args.width, args.height)
                sys.stdout.write("\x1b[H\x1b[2J" + frame + "\n")
                sys.stdout.flush()
            time.sleep(args.refresh_s)
    except KeyboardInterrupt:
        pass
    return 0
