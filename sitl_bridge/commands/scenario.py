"""``swarmsearch scenario list|show NAME``: the shipped scenarios and what they contain."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging

HELP = "list the shipped scenarios or show one in full"
DESCRIPTION = """List the scenarios shipped with swarmsearch, or show one as validated JSON.

examples:
  swarmsearch scenario list
  swarmsearch scenario show paper
  swarmsearch scenario show path/to/my_scenario.toml"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    sub.add_parser("list", help="one line per shipped scenario")
    show = sub.add_parser("show", help="the whole scenario, validated, as JSON")
    show.add_argument("name", help="a shipped scenario name or a path to a .toml file")


def run(args: argparse.Namespace) -> int:
    from sim.scenario import load_scenario, scenario_names

    if args.action == "list":
        for name in scenario_names():
            s = load_scenario(name)
            size = "x".join(f"{v:g}" for v in s.space.size)
            print(f"{name:14s} {size:>10s}  uav={s.n_uav} targets={s.n_targets} "  # noqa: T201
                  f"obstacles={s.n_obstacles} layout={s.layout}  {s.description}")
        return 0
    from sim.comm import comm_warnings

    scenario = load_scenario(args.name)
    for warning in comm_warnings(scenario):  # a valid experiment, but most likely not the one meant
        log.warning("%s", warning)
    print(json.dumps(dataclasses.asdict(scenario), indent=2))  # noqa: T201
    return 0
