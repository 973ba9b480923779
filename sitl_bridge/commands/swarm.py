"""``swarmsearch swarm``: fly a whole simulated swarm (server + one agent per UAV) and report."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

HELP = "fly a simulated swarm end to end: autopilot server, one agent per UAV, report and pictures"
DESCRIPTION = """Fly a whole simulated swarm from one command: starts `swarmsearch sitl` (all vehicles in one
process) and one `swarmsearch agent` per UAV, each its own process group, on free ports (or
PX4's 14540+i with --px4-ports), with one swarm id and one clock epoch, and shows live
progress on stderr. At the end (every agent done, --timeout-s, Ctrl-C) it stops everything
and writes to --out: report.json (from the simulator's ground truth), world.jsonl (the
recorded world truth), trajectories_3d.png and trajectories_top.png, stats.json (the
server's), tlogs/vehicle<sysid>.tlog, agent<i>.jsonl (the agents' logs) and *.out (their
output). A crashed agent is reported and the others fly on. A scenario with [attrition] (e.g.
attrition) fails UAVs at its seeded times: a failed UAV's agent leaves (exit 3), report.json
lists it under uav_failures and the pictures mark it with a cross; it is no failed mission.
Exit code 0 on mission success (every target found by the UAVs still flying, no collision,
every agent ended normally or left on its vehicle's planned failure), 1 otherwise.

examples:
  swarmsearch swarm --scenario paper --speed 4
  swarmsearch swarm --scenario paper --policy runs/paper/policy.npz --out runs/swarm-paper
  swarmsearch swarm --scenario paper --policy paper.onnx --speed 4     # an exported ONNX model
  swarmsearch swarm --scenario large --speed 1 --out runs/large8
  swarmsearch swarm --scenario moving-targets --speed 2 --policy bayes-search   # a scripted baseline
  swarmsearch swarm --scenario attrition --policy lawnmower --speed 1   # 2 of 8 UAVs fail mid-search
  swarmsearch swarm --scenario paper --speed 4 --autopilot ardupilot --backend pymavlink   # ArduCopter swarm"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.policy_options import add_policy_meta_argument

    parser.add_argument("--scenario", default="paper", help="shipped scenario name or .toml path (default paper)")
    parser.add_argument("--vehicles", type=int, default=None, help="number of UAVs (default: the scenario's)")
    parser.add_argument("--policy", default=None,
                        help="shipped policy name, .npz path, .onnx model or python:package.module:factory "
                        "(default: the scenario's), or a scripted baseline the agents fly: lawnmower (a failed UAV's "
                        "unswept lanes handed to the survivors next to it), herding-sweep (the lanes laid out "
                        "to corner fleeing targets), drift-sweep (every pass at mid-height, for wandering "
                        "targets), pooled-sweep (lanes pooled over the team, with spare passes for "
                        "lost UAVs), bayes-search or greedy-frontier "
                        "(see swarmsearch agent --help)")
    add_policy_meta_argument(parser)
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/swarm-<scenario>-<time>)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated world (default 0)")
    parser.add_argument("--backend", choices=("mavsdk", "pymavlink"), default="mavsdk",
                        help="the agents' MAVLink client (default mavsdk)")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                        help="firmware the simulated vehicles behave as (default px4; ardupilot: ArduCopter, "
                        "flown in GUIDED; use --backend pymavlink: MAVSDK does not ask for the streams its health "
                        "check needs)")
    parser.add_argument("--timeout-s", type=float, default=None,
                        help="stop after this many wall seconds (default: the mission limit / speed + 90)")
    parser.add_argument("--px4-ports", action="store_true",
                        help="use PX4 SITL's ports (vehicles bind 14580+i and send to 14540+i) instead of free ones")
    parser.add_argument("--on-complete", choices=("hold", "land", "rtl"), default="hold",
                        help="what the UAVs do once every target is found (default hold)")
    parser.add_argument("--world-hz", type=float, default=10.0,
                        help="world-truth messages per simulated second, the report's resolution (default 10)")
    parser.add_argument("--sampled", action="store_true",
                        help="agents draw actions from the policy's distribution instead of the greedy choice, "
                        "seeded from --seed and their UAV index (default: the policy's recommended mode)")
    parser.add_argument("--greedy", action="store_true",
                        help="agents take the policy's most probable action, whatever mode it recommends")
    parser.add_argument("--comm-model", choices=("scenario", "off"), default=None,
                        help="the agents' --comm-model: 'scenario' (their default) passes peers' team messages "
                        "through the scenario's [comm] radio, 'off' takes them as zenoh delivers them; the "
                        "losses are seeded from --seed")
    parser.add_argument("--agent-wave", type=int, default=None, metavar="N",
                        help="start the agents N at a time, each wave once the one before has connected to its "
                        "vehicles (0: all at once; default: all at once up to 16 UAVs, else 8 at a time, so that "
                        "a large team's start-up does not starve the simulated vehicles)")
    from sitl_bridge.swarm.bus_topology import BUS_HELP, BUS_TOPOLOGIES

    parser.add_argument("--bus", choices=BUS_TOPOLOGIES, default="peer", help=BUS_HELP)
    parser.add_argument("--no-plots", action="store_true", help="do not draw the trajectory pictures")
    parser.add_argument("--web", action="store_true",
                        help="also serve the live 3D page (swarmsearch web) on loopback and print its address")
    parser.add_argument("--port", type=int, default=8765, help="with --web: the page's TCP port (default 8765; "
                        "0 picks a free one)")


def _ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f} ms"


def _hz(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f} Hz"


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.commands.policy_options import policy_meta_from_args
    from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm

    out = args.out or Path("runs") / f"swarm-{Path(args.scenario).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    config = SwarmConfig(scenario=args.scenario, vehicles=args.vehicles, policy=args.policy,
                         policy_meta=tuple(policy_meta_from_args(args).items()), speed=args.speed,
                         out_dir=out, seed=args.seed, backend=args.backend, autopilot=args.autopilot,
                         timeout_s=args.timeout_s,
                         px4_ports=args.px4_ports, on_complete=args.on_complete, world_hz=args.world_hz,
                         plots=not args.no_plots, agent_verbose=max(1, args.verbose),
                         sampled=args.sampled, greedy=args.greedy, web_port=args.port if args.web else None,
                         comm_model=args.comm_model, agent_wave=args.agent_wave, bus=args.bus)
    report = run_swarm(config)
    found, total = report["targets_found"], report["targets_total"]
    t_all = report["time_to_find_all_s"]
    verdict = "SUCCESS" if report["success"] else "FAILED"
    print(f"swarmsearch swarm: {verdict}: {found}/{total} targets found"  # noqa: T201
          f"{f' in {t_all:.1f} s simulated' if t_all is not None else ''}, {report['collisions']} collisions, "
          f"agents failed {report['agents_failed'] or 'none'} ({report['run']['stop_reason']})")
    for failure in report["uav_failures"]:
        print(f"swarmsearch swarm: UAV {failure['uav']} failed as planned at {failure['time_s']:.1f} s simulated "  # noqa: T201
              f"(scenario step {failure['step']}); the others searched on")
    rt = report["real_time"]
    if not rt["holds_real_time"]:
        print(f"swarmsearch swarm: did NOT hold real time: worst decision p99 {_ms(rt['decision_ms_p99_worst'])}, "  # noqa: T201
              f"slowest setpoint stream {_hz(rt['setpoint_hz_slowest'])} (bounds: p99 <= "
              f"{rt['bounds']['decision_p99_ms']:g} ms, >= {rt['bounds']['setpoint_hz_min']:g} Hz)")
    print(f"  report:   {out / 'report.json'}", file=sys.stdout)  # noqa: T201
    for picture in report["pictures"]:
        print(f"  picture:  {picture}")  # noqa: T201
    print(f"  logs:     {out}/agent<i>.jsonl, {out}/tlogs/, {out}/world.jsonl")  # noqa: T201
    return 0 if report["success"] else 1
