"""``swarmsearch agent``: one UAV's agent process (policy + zenoh swarm bus + tracker + MAVLink)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

HELP = "run one UAV's search agent against an autopilot (simulated or real)"
DESCRIPTION = """Run the search agent of UAV I: it connects to the autopilot over MAVLink, takes
off to the UAV's start altitude, enters OFFBOARD and flies the trained policy, sharing what it
knows with its peers over zenoh (peer-to-peer by default) and tracking obstacles from the radar
topic swarmsearch/<swarm-id>/uav/<I>/radar with Kalman filters. When the team has found every
target it holds (or lands / returns, by --on-complete). Ctrl-C holds the vehicle and leaves.

The default connection is udpin://0.0.0.0:(14540+I), where PX4 SITL (and `swarmsearch sitl`)
instance I sends. Serial and TCP URLs work the same way (serial:///dev/ttyUSB0:57600,
tcp://192.168.1.10:5760, udpout://10.0.0.2:14550).

examples:
  swarmsearch agent --uav 0 --scenario paper --policy paper
  swarmsearch agent --uav 2 --scenario paper --policy paper --backend pymavlink --signing-key swarm.key
  swarmsearch agent --uav 0 --scenario paper --policy paper --connect serial:///dev/ttyACM0:921600 --dry-run"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--uav", type=int, required=True, help="this UAV's index I (0-based; MAVLink sysid I+1)")
    parser.add_argument("--scenario", default="paper", help="scenario name or .toml path (default: paper)")
    parser.add_argument("--policy", default=None,
                        help="trained policy: shipped name or .npz path (default: the scenario's name)")
    parser.add_argument("--connect", default=None, help="autopilot URL (default udpin://0.0.0.0:(14540+I))")
    parser.add_argument("--backend", choices=("mavsdk", "pymavlink"), default="mavsdk",
                        help="MAVLink client: mavsdk (PX4, default) or pymavlink (ArduPilot, signing)")
    parser.add_argument("--signing-key", default=None, help="MAVLink 2 signing key file (pymavlink backend)")
    parser.add_argument("--swarm-id", default="default", help="zenoh key prefix swarmsearch/<ID>/ (default: default)")
    parser.add_argument("--zenoh-config", default=None, help="zenoh JSON5 config file (endpoints, TLS, ACL)")
    parser.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                        help="zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable)")
    parser.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                        help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--no-multicast", action="store_true", help="disable zenoh multicast scouting")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per wall second of the autopilot server (default 1)")
    parser.add_argument("--clock-epoch", type=float, default=None,
                        help="Unix time at which the simulator's clock started (given by the launcher)")
    parser.add_argument("--on-complete", choices=("hold", "land", "rtl"), default="hold",
                        help="what to do once the team found every target (default hold)")
    parser.add_argument("--max-speed", type=float, default=None, help="speed limit in m/s (default: the scenario's)")
    parser.add_argument("--max-mission-s", type=float, default=None,
                        help="give up (and hold) after this many swarm seconds of search "
                        "(default: the scenario's max_steps * step_s)")
    parser.add_argument("--sampled", action="store_true",
                        help="draw actions from the policy's distribution instead of its most probable one "
                        "(better for policies whose greedy choice loops, e.g. large: see policy/artifacts/README.md)")
    parser.add_argument("--sample-seed", type=int, default=0,
                        help="seed of --sampled's draws, combined with --uav (default 0)")
    parser.add_argument("--dry-run", action="store_true",
                        help="connect, track, decide and log setpoints; never arm, take off or send them")
    parser.add_argument("--log", default=None, help="JSON-lines event log file (default: none)")
    hil = parser.add_argument_group("real vehicles (hardware in the loop)")
    hil.add_argument("--arm", action="store_true",
                     help="confirm that the agent may arm and fly a real vehicle (required unless the URL is a "
                     "local simulator's: UDP on loopback or udpin://0.0.0.0)")
    hil.add_argument("--real-vehicle", action="store_true",
                     help="treat the vehicle as real whatever the URL (launch_scripts/hil_agent.sh sets it)")
    hil.add_argument("--geofence-m", type=float, default=None, metavar="R",
                     help="keep within R metres of home (north/east) and R metres up, inside the scenario box")
    hil.add_argument("--max-home-offset-m", type=float, default=None, metavar="D",
                     help="refuse to start when the vehicle's GPS fix or local position is more than D metres from "
                     "the scenario's start of this UAV (default 15)")


def _install_sigterm() -> None:
    def _raise(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _raise)


def run(args: argparse.Namespace) -> int:
    from policy.runtime.numpy_runtime import PolicyRuntime
    from sim.actions import action_set_for
    from sim.scenario import load_scenario
    from sitl_bridge.agent import hil
    from sitl_bridge.agent.eventlog import EventLog
    from sitl_bridge.agent.runner import AgentOptions, AgentRunner
    from sitl_bridge.agent.swarm_clock import SwarmClock
    from sitl_bridge.bus.config import BusError, zenoh_config
    from sitl_bridge.bus.session import SwarmBus
    from sitl_bridge.bus.wire import DEFAULT_LIMITS, MessageLimits
    from sitl_bridge.links.factory import make_link

    scenario = load_scenario(args.scenario)
    if not 0 <= args.uav < scenario.n_uav:
        raise ValueError(f"--uav {args.uav}: scenario '{scenario.name}' has UAVs 0..{scenario.n_uav - 1}")
    policy = PolicyRuntime.from_file(args.policy or scenario.name, scenario=scenario,
                                     action_set=action_set_for(scenario.uav.action_set))
    url = args.connect or f"udpin://0.0.0.0:{14540 + args.uav}"
    hil.check_arm_consent(url, arm=args.arm, dry_run=args.dry_run, force_real=args.real_vehicle)
    link = make_link(args.backend, url, system_id=args.uav + 1, signing_key_file=args.signing_key)
    checked = hil.HomeCheckedLink(link, scenario, args.uav,
                                  args.max_home_offset_m if args.max_home_offset_m is not None
                                  else hil.DEFAULT_MAX_HOME_OFFSET_M)
    fence = None
    if args.geofence_m is not None:
        from sitl_bridge.agent.decision import safety_config_for

        fence = hil.fenced_safety_config(safety_config_for(scenario, args.max_speed), scenario, args.uav,
                                         args.geofence_m)
    clock = SwarmClock(speed=args.speed, epoch_unix_s=args.clock_epoch, resync_s=0.25 * max(args.speed, 1.0))
    config = zenoh_config(args.zenoh_config, listen=args.zenoh_listen, connect=args.zenoh_connect,
                          multicast_scouting=False if args.no_multicast else None, lease_s=1.0)
    events = EventLog(Path(args.log) if args.log else None)
    options = AgentOptions(uav=args.uav, swarm_id=args.swarm_id, on_complete=args.on_complete,
                           dry_run=args.dry_run, greedy=not args.sampled,
                           sample_seed=args.sample_seed, max_speed_m_s=args.max_speed,
                           max_mission_s=args.max_mission_s)
    _install_sigterm()
    try:
        # only the scenario's UAV indices and visit cells are team members' (others: dropped, "invalid")
        # freshness windows are wall-clock tolerances: in swarm seconds they grow with --speed
        limits = MessageLimits(max_uav=scenario.n_uav, grid_shape=scenario.space.grid_shape,
                               max_age_s=DEFAULT_LIMITS.max_age_s * max(args.speed, 1.0),
                               max_future_s=DEFAULT_LIMITS.max_future_s * max(args.speed, 1.0))
        bus = SwarmBus(args.swarm_id, args.uav, config=config, clock=clock.now, limits=limits)
        try:
            bus.open()
        except BusError as exc:  # name what was asked for: zenoh's own text may not
            raise BusError(f"{exc} (zenoh config file {args.zenoh_config!r}, listen {args.zenoh_listen}, "
                           f"connect {args.zenoh_connect})") from None
        with bus:
            runner = AgentRunner(scenario, policy, checked, bus, options, clock, events)  # type: ignore[arg-type]
            if fence is not None:
                runner.maker.safety = fence
            summary = runner.run()
    finally:
        link.close()
        events.close()
    print(f"uav {args.uav}: {summary.outcome}; {summary.steps} steps, "  # noqa: T201
          f"{summary.targets_found}/{scenario.n_targets} targets known", file=sys.stderr)
    return 0 if summary.outcome in ("complete", "interrupted") else 1
