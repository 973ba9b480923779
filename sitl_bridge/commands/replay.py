"""``swarmsearch replay``: play a finished swarm run back on the browser page."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

HELP = "play a finished swarm run back in the browser (its world.jsonl, with a time slider)"
DESCRIPTION = """Serve the page of `swarmsearch web` playing back a finished run of `swarmsearch swarm` from
its recorded world truth (RUN_DIR/world.jsonl; RUN_DIR/report.json names the scenario, whose
box is drawn): the UAVs with their trails, obstacles with their tracks, targets found and not
found, and a clock, with play/pause and a time slider. Team messages are not recorded, so a
replayed UAV shows where it was, not what it knew.

examples:
  swarmsearch replay runs/swarm-paper
  swarmsearch replay runs/large8 --speed 4 --port 8080"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.web import add_page_arguments

    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder of swarmsearch swarm (--out)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per wall second of the playback (default 1)")
    parser.add_argument("--scenario", default=None, help="scenario whose box is drawn (default: the report's)")
    add_page_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.commands.web import serve_until_stopped
    from sitl_bridge.web.replay import load_recording, replay_greeting
    from sitl_bridge.web.server import PageServer

    if not args.speed > 0:
        raise ValueError(f"--speed must be > 0, got {args.speed}")
    recording = load_recording(args.run_dir)
    greeting = replay_greeting(recording, speed=args.speed, scenario=args.scenario)
    with PageServer(args.host, args.port, greeting=lambda: greeting) as server:
        log.info("replaying %d world messages of swarm %s", len(recording.worlds), recording.swarm_id)
        serve_until_stopped(server.url, args.duration)
    return 0
