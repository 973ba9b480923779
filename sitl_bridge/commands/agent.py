"""``swarmsearch agent``: one UAV's agent process (policy + zenoh swarm bus + tracker + MAVLink)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from sitl_bridge.agent.config import (
    AGENT_BASELINES,
    COMM_MODELS,
    DEFAULT_BRAKE_ACCEL_M_S2,
    DEFAULT_MAP_DIGEST_STEPS,
    ON_COMPLETE,
)

if TYPE_CHECKING:
    from sitl_bridge.agent.config import AgentConfig

HELP = "run one UAV's search agent against an autopilot (simulated or real)"
DESCRIPTION = """Run the search agent of UAV I: it connects to the autopilot over MAVLink, takes
off to the UAV's start altitude, enters OFFBOARD and flies the trained policy, sharing what it
knows with its peers over zenoh (peer-to-peer by default) and tracking obstacles from the radar
topic swarmsearch/<swarm-id>/uav/<I>/radar with Kalman filters. When the team has found every
target it holds (or lands / returns, by --on-complete). Ctrl-C holds the vehicle and leaves.

If the vehicle fails (its HEARTBEAT says MAV_STATE_EMERGENCY, e.g. a planned failure of
`swarmsearch sitl --scenario attrition`) the agent stops commanding it, tells its peers (team
status "failsafe"), leaves the bus and exits 3. With --policy lawnmower the survivors plan their
lanes again over the UAVs they still hear. Exit codes: 0 mission complete or interrupted, 1 other
ends (time limit, ...), 2 refused to start or an error, 3 the vehicle failed.

The default connection is udpin://0.0.0.0:(14540+I), where PX4 SITL (and `swarmsearch sitl`)
instance I sends. Serial and TCP URLs work the same way (serial:///dev/ttyUSB0:57600,
tcp://192.168.1.10:5760, udpout://10.0.0.2:14550).

examples:
  swarmsearch agent --uav 0 --scenario paper --policy paper
  swarmsearch agent --uav 0 --scenario paper --policy paper.onnx        # swarmsearch export, or any trainer
  swarmsearch agent --uav 0 --scenario paper --policy theirs.onnx \\
      --policy-meta layout_version=3,obs_dim=105,action_set=paper5,n_actions=5   # a model without our metadata
  swarmsearch agent --uav 0 --scenario paper --policy python:my_pkg.policies:make_policy
  swarmsearch agent --uav 2 --scenario paper --policy paper --backend pymavlink --signing-key swarm.key
  swarmsearch agent --uav 0 --scenario paper --policy paper --connect serial:///dev/ttyACM0:921600 --dry-run
  swarmsearch agent --uav 3 --scenario moving-targets --policy bayes-search    # a scripted baseline
  swarmsearch agent --uav 3 --scenario attrition --policy large --comm-model off   # a real radio's own limits"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.policy_options import add_policy_meta_argument
    from sitl_bridge.commands.zenoh_options import add_zenoh_arguments
    from sitl_bridge.links.factory import BACKENDS, DEFAULT_BACKEND
    from sitl_bridge.tracking.registry import DEFAULT_TRACKER, TRACKERS, describe_tracker

    parser.add_argument("--uav", type=int, required=True, help="this UAV's index I (0-based; MAVLink sysid I+1)")
    parser.add_argument("--scenario", default="paper", help="scenario name or .toml path (default: paper)")
    parser.add_argument("--policy", default=None,
                        help="the policy: a shipped name or .npz path, an exported .onnx model (the onnx extra), "
                        "or python:package.module:factory (default: the scenario's name); or a scripted baseline "
                        f"({', '.join(AGENT_BASELINES)}) flown through the same decision path (guard, time budget, "
                        "safety layer), torch-free and for any team size: lawnmower flies this UAV's lanes of the "
                        "sweep from its own position and takes its share of a lost peer's unswept lanes; "
                        "herding-sweep flies the sweep laid out to corner targets "
                        "that flee (layers and lane ends that reach the floor, ceiling and walls); drift-sweep flies "
                        "every pass at mid-height, for targets that wander; pooled-sweep flies lanes pooled over "
                        "the team at one layer, a lost peer's unswept lanes going to its neighbours; bayes-search "
                        "keeps a target-probability map updated from its "
                        "own radar sweeps and those of the peers it hears, and flies to the most expected "
                        "detection per step of travel; greedy-frontier flies to the nearest least-visited cell of "
                        "its team map")
    add_policy_meta_argument(parser)
    parser.add_argument("--connect", default=None, help="autopilot URL (default udpin://0.0.0.0:(14540+I))")
    parser.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                        help="MAVLink client: mavsdk (PX4, default) or pymavlink (ArduPilot, signing)")
    parser.add_argument("--signing-key", default=None, help="MAVLink 2 signing key file (pymavlink backend)")
    parser.add_argument("--tracker", choices=tuple(TRACKERS), default=DEFAULT_TRACKER,
                        help=f"obstacle tracker (default {DEFAULT_TRACKER}): " + "; ".join(
                            f"{name}: {describe_tracker(name)}" for name in TRACKERS))
    parser.add_argument("--swarm-id", default="default", help="zenoh key prefix swarmsearch/<ID>/ (default: default)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per wall second of the autopilot server (default 1)")
    parser.add_argument("--clock-epoch", type=float, default=None,
                        help="Unix time at which the simulator's clock started (given by the launcher)")
    parser.add_argument("--on-complete", choices=ON_COMPLETE, default="hold",
                        help="what to do once the team found every target (default hold)")
    parser.add_argument("--max-speed", type=float, default=None, help="speed limit in m/s (default: the scenario's)")
    parser.add_argument("--brake-accel", type=float, default=DEFAULT_BRAKE_ACCEL_M_S2, metavar="M_S2",
                        help="the vehicle's acceleration in m/s^2 that the safety layer assumes when it predicts "
                        "where a command (and the braking after it) takes the vehicle: set it to the autopilot's "
                        "(PX4 MPC_ACC_HOR, ArduCopter WPNAV_ACCEL / 100): only that value keeps the avoid "
                        f"distance, a wrong one in either direction keeps less (default {DEFAULT_BRAKE_ACCEL_M_S2:g})")
    parser.add_argument("--max-mission-s", type=float, default=None,
                        help="give up (and hold) after this many swarm seconds of search "
                        "(default: the scenario's max_steps * step_s)")
    parser.add_argument("--sampled", action="store_true",
                        help="draw actions from the policy's distribution instead of its most probable one "
                        "(better for policies whose greedy choice loops, e.g. large: see policy/artifacts/README.md); "
                        "default: the policy's recommended mode")
    parser.add_argument("--greedy", action="store_true",
                        help="take the policy's most probable action, whatever mode the policy recommends")
    parser.add_argument("--sample-seed", type=int, default=0,
                        help="seed of --sampled's draws, combined with --uav (default 0)")
    parser.add_argument("--comm-model", choices=COMM_MODELS, default="scenario",
                        help="peers' team messages: 'scenario' (default) passes them through the scenario's [comm] "
                        "radio (heard only within comm.range of this UAV, lost with comm.drop_prob, "
                        "comm.delay_steps decision steps late), as the policy saw in training; 'off' takes them "
                        "as zenoh delivers them (a real radio, with its own range and losses). A scenario "
                        "without [comm] has perfect comms either way")
    parser.add_argument("--comm-seed", type=int, default=0,
                        help="seed of the comm model's losses, combined with --uav and each message's sender "
                        "and sequence number, so a run repeats (default 0)")
    parser.add_argument("--map-digest-steps", type=int, default=DEFAULT_MAP_DIGEST_STEPS, metavar="N",
                        help="put the whole team map (a bitset of the visit grid) in every N-th own team message, "
                        "so that peers repair visits they missed (lost messages, a partition); it is also sent "
                        "once whenever a peer is heard anew (new, back after it was lost or silent, restarted). "
                        f"0: only then (default {DEFAULT_MAP_DIGEST_STEPS}, one message per decision step)")
    parser.add_argument("--dry-run", action="store_true",
                        help="connect, track, decide and log setpoints; never arm, take off or send them")
    parser.add_argument("--log", default=None, help="JSON-lines event log file (default: none)")
    add_zenoh_arguments(parser)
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


def agent_config_from_args(args: argparse.Namespace) -> AgentConfig:
    """The agent's typed configuration from its parsed options: the one place they are read.

    Raises ValueError naming the flag of a bad value (a bad --connect URL, --speed 0, ...),
    and BusError naming a bad zenoh file or endpoint.
    """
    from sitl_bridge.agent.config import (
        DEFAULT_MAX_HOME_OFFSET_M,
        AgentConfig,
        AgentOptions,
        ClockSettings,
        HilSettings,
        LinkSettings,
    )
    from sitl_bridge.commands.policy_options import policy_meta_from_args
    from sitl_bridge.commands.zenoh_options import describe_zenoh_args, zenoh_config_from_args
    from sitl_bridge.mavlink.urls import LinkUrlError, default_url, parse_link_url

    flight = AgentOptions(uav=args.uav, swarm_id=args.swarm_id, on_complete=args.on_complete, dry_run=args.dry_run,
                          greedy=not args.sampled, sample_seed=args.sample_seed, max_speed_m_s=args.max_speed,
                          brake_accel_m_s2=args.brake_accel,
                          max_mission_s=args.max_mission_s, comm_model=args.comm_model, comm_seed=args.comm_seed,
                          map_digest_steps=args.map_digest_steps)
    try:
        url = parse_link_url(args.connect if args.connect is not None else default_url(args.uav))
    except LinkUrlError as exc:
        raise LinkUrlError(f"--connect: {exc}") from None
    return AgentConfig(
        scenario=args.scenario, policy=args.policy, policy_meta=tuple(policy_meta_from_args(args).items()),
        flight=flight,
        link=LinkSettings(url=url, backend=args.backend,
                          signing_key_file=Path(args.signing_key) if args.signing_key else None),
        hil=HilSettings(arm=args.arm, real_vehicle=args.real_vehicle, geofence_m=args.geofence_m,
                        max_home_offset_m=args.max_home_offset_m if args.max_home_offset_m is not None
                        else DEFAULT_MAX_HOME_OFFSET_M),
        clock=ClockSettings(speed=args.speed, epoch_unix_s=args.clock_epoch),
        zenoh_config=zenoh_config_from_args(args, lease_s=1.0), zenoh_origin=describe_zenoh_args(args),
        tracker=args.tracker, log_path=Path(args.log) if args.log else None)


def _install_sigterm() -> None:
    def _raise(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _raise)


def run(args: argparse.Namespace) -> int:
    if args.sampled and args.greedy:
        raise ValueError("--sampled and --greedy exclude each other")
    return run_agent(agent_config_from_args(args), mode_from_policy=not (args.sampled or args.greedy))


def with_policy_mode(config: AgentConfig, policy: object) -> AgentConfig:
    """``config`` flying the mode the policy recommends (its contract's ``recommended_mode``)."""
    import dataclasses

    contract = getattr(policy, "contract", None)
    if contract is None:
        return config
    greedy = contract.recommended_mode == "greedy"
    log.info("mode %s: the policy's recommended mode (--greedy / --sampled override it)",
             "greedy" if greedy else "sampled")
    return dataclasses.replace(config, flight=dataclasses.replace(config.flight, greedy=greedy))


def run_agent(config: AgentConfig, *, mode_from_policy: bool = False) -> int:
    """Load the scenario and policy (:func:`sitl_bridge.agent.advised_policy.load_agent_policy`:
    checked against the scenario before anything is armed, its advisor beside it if it has
    one), check the vehicle may be flown, build the link, bus and tracker from ``config`` and fly
    (:class:`~sitl_bridge.agent.runner.AgentRunner`). ``mode_from_policy``: fly the policy's
    recommended mode instead of ``config.flight.greedy`` (neither --greedy nor --sampled given).
    Returns the process exit code (:mod:`sitl_bridge.agent.exit_codes`): 0 when the mission
    completed or was interrupted, 3 when the vehicle failed, 1 otherwise."""
    from sim.scenario import load_scenario
    from sitl_bridge.agent import hil
    from sitl_bridge.agent.advised_policy import load_agent_policy
    from sitl_bridge.agent.decision import safety_config_for
    from sitl_bridge.agent.eventlog import EventLog
    from sitl_bridge.agent.exit_codes import EXIT_VEHICLE_FAILED, VEHICLE_FAILED_OUTCOME
    from sitl_bridge.agent.runner import AgentRunner
    from sitl_bridge.agent.swarm_clock import SwarmClock
    from sitl_bridge.bus.config import BusError
    from sitl_bridge.bus.session import SwarmBus
    from sitl_bridge.bus.wire import DEFAULT_LIMITS, MessageLimits
    from sitl_bridge.links.factory import make_link
    from sitl_bridge.tracking.config import tracker_config_for
    from sitl_bridge.tracking.registry import make_tracker

    scenario = load_scenario(config.scenario)
    uav = config.uav
    if not uav < scenario.n_uav:
        raise ValueError(f"--uav {uav}: scenario '{scenario.name}' has UAVs 0..{scenario.n_uav - 1}")
    policy = load_agent_policy(config.policy, scenario, uav, dict(config.policy_meta))
    if mode_from_policy:
        config = with_policy_mode(config, policy)
    hil.check_arm_consent(config.link.url, arm=config.hil.arm, dry_run=config.flight.dry_run,
                          force_real=config.hil.real_vehicle)
    safety = safety_config_for(scenario, config.flight.max_speed_m_s,
                               brake_accel_m_s2=config.flight.brake_accel_m_s2)
    if config.hil.geofence_m is not None:
        safety = hil.fenced_safety_config(safety, scenario, uav, config.hil.geofence_m)
    tracker = make_tracker(config.tracker, tracker_config_for(scenario))
    scale = config.clock.tolerance_scale
    clock = SwarmClock(speed=config.clock.speed, epoch_unix_s=config.clock.epoch_unix_s, resync_s=0.25 * scale)
    link = make_link(config.link.backend, config.link.url, system_id=config.system_id,
                     signing_key_file=config.link.signing_key_file)
    checked = hil.HomeCheckedLink(link, scenario, uav, config.hil.max_home_offset_m)
    events = EventLog(config.log_path)
    _install_sigterm()
    try:
        # only the scenario's UAV indices and visit cells are team members' (others: dropped, "invalid")
        # freshness windows are wall-clock tolerances: in swarm seconds they grow with --speed
        limits = MessageLimits(max_uav=scenario.n_uav, grid_shape=scenario.space.grid_shape,
                               max_age_s=DEFAULT_LIMITS.max_age_s * scale,
                               max_future_s=DEFAULT_LIMITS.max_future_s * scale)
        bus = SwarmBus(config.flight.swarm_id, uav, config=config.zenoh_config, clock=clock.now, limits=limits)
        try:
            bus.open()
        except BusError as exc:  # name what was asked for: zenoh's own text may not
            raise BusError(f"{exc} ({config.zenoh_origin})") from None
        with bus:
            runner = AgentRunner(scenario, policy, checked, bus, tracker, config.flight,  # type: ignore[arg-type]
                                 clock, events, safety=safety)
            summary = runner.run()
    finally:
        link.close()
        events.close()
    print(f"uav {uav}: {summary.outcome}; {summary.steps} steps, "  # noqa: T201
          f"{summary.targets_found}/{scenario.n_targets} targets known", file=sys.stderr)
    if summary.outcome == VEHICLE_FAILED_OUTCOME:
        return EXIT_VEHICLE_FAILED
    return 0 if summary.outcome in ("complete", "interrupted") else 1
