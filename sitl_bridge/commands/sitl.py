"""``swarmsearch sitl``: N simulated PX4-like autopilots of a scenario over MAVLink/UDP."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import time
from pathlib import Path

HELP = "simulated autopilots over MAVLink: one process flies N vehicles (PX4 SITL ports)"
DESCRIPTION = """Simulated PX4-like autopilots over MAVLink. Vehicle i (0-based) has system id i+1,
binds UDP BIND_BASE_PORT+i and sends to TARGET_HOST:BASE_PORT+i, as PX4 SITL does, so a
client listens with udpin://0.0.0.0:14540+i (MAVSDK) or udpin:0.0.0.0:14540+i (pymavlink).

examples:
  swarmsearch sitl --scenario paper
  swarmsearch sitl --scenario large --vehicles 8 --speed 2 --tlog-dir runs/tlogs
  swarmsearch sitl --scenario paper --gcs udp:127.0.0.1:14550
  swarmsearch sitl --scenario paper --signing-key swarm.key   # MAVLink 2 signing (swarmsearch keygen)
  swarmsearch sitl --scenario paper --autopilot ardupilot      # ArduCopter: GUIDED, LOITER, RTL, ...

With --signing-key the vehicles sign everything they send and refuse unsigned commands and
setpoints (only RADIO_STATUS, RADIO, ADSB_VEHICLE and COLLISION may come unsigned, as on
PX4/ArduPilot), wrongly signed frames and replays; refusals are counted in the statistics.
The last signing timestamp is kept in --signing-state (default KEY.sitl.state) so a restart
cannot reopen replays. MAVSDK cannot sign: use the pymavlink agent backend with the same key.

A scenario with [attrition] (e.g. attrition) fails vehicles as the simulator fails UAVs: the
same seeded draw (from --seed) picks which and at which step, and step k is simulated second
k * step_s of the server. A failed vehicle's motors stop: it falls where it is, lands and
disarms there, its HEARTBEAT says MAV_STATE_EMERGENCY from then on (both --autopilot kinds),
one STATUSTEXT says "Vehicle failure: motors stopped", it refuses commands (MAV_RESULT_FAILED)
and ignores setpoints, and its radar sees nothing. --stats-json lists them under uav_failures."""

log = logging.getLogger(__name__)


def parse_udp_address(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (or ``HOST:PORT``) -> (host, port); ValueError names the problem."""
    body = text[4:] if text.startswith("udp:") else text
    host, sep, port = body.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--gcs: expected udp:HOST:PORT, got {text!r}")
    return host, int(port)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.commands.zenoh_options import add_zenoh_arguments

    parser.add_argument("--scenario", default="paper", help="shipped scenario name or .toml path (default paper)")
    parser.add_argument("--vehicles", type=int, default=None, help="number of vehicles (default: the scenario's)")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                        help="firmware the vehicles behave as: px4 (default) or ardupilot (ArduCopter: "
                        "MAV_AUTOPILOT_ARDUPILOTMEGA, copter modes, ArduPilot parameters, streams only when asked)")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    parser.add_argument("--gcs", default=None, help="also send to a ground station, e.g. udp:127.0.0.1:14550")
    parser.add_argument("--tlog-dir", type=Path, default=None, help="write vehicle<sysid>.tlog files here")
    parser.add_argument("--clock-epoch", type=float, default=None,
                        help="Unix time the swarm clock starts from; with --speed X stamps read "
                        "epoch + (now - epoch) * X, as agents given the same epoch expect")
    parser.add_argument("--seed", type=int, default=0, help="seed of the world's randomness (default 0)")
    parser.add_argument("--base-port", type=int, default=14540, help="vehicle i sends to BASE_PORT+i (14540)")
    parser.add_argument("--target-host", default="127.0.0.1", help="where vehicles send first (127.0.0.1)")
    parser.add_argument("--bind-host", default="0.0.0.0", help="address the vehicle sockets bind (0.0.0.0)")
    parser.add_argument("--bind-base-port", type=int, default=14580,
                        help="vehicle i binds BIND_BASE_PORT+i (14580, as PX4); 0 picks free ports")
    parser.add_argument("--gcs-bind-base-port", type=int, default=18570,
                        help="GCS link of vehicle i binds this +i (18570, as PX4); 0 picks free ports")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="simulation ticks per simulated second")
    parser.add_argument("--ready-after", type=float, default=1.0,
                        help="simulated seconds from boot until the vehicles may arm (default 1)")
    parser.add_argument("--battery-drain", type=float, default=0.0,
                        help="battery percent used per minute with motors on (default 0: no drain)")
    parser.add_argument("--swarm-id", default=None,
                        help="publish radar and world truth over zenoh under swarmsearch/<ID>/... (off if unset)")
    parser.add_argument("--radar-hz", type=float, default=None,
                        help="radar scans per simulated second (default: one per scenario step)")
    parser.add_argument("--world-hz", type=float, default=5.0, help="world-truth messages per simulated second")
    parser.add_argument("--no-obstacles", action="store_true",
                        help="fly without the scenario's obstacles (no obstacle collisions, no radar)")
    parser.add_argument("--signing-key", type=Path, default=None,
                        help="MAVLink 2 signing key file (from swarmsearch keygen): sign and require signatures")
    parser.add_argument("--signing-state", type=Path, default=None,
                        help="signing timestamp state file (default: KEY.sitl.state next to the key)")
    parser.add_argument("--serial-pty", action="store_true",
                        help="also expose every vehicle on a pseudo-terminal (its /dev/pts path is printed), as a "
                        "flight controller's serial port: connect with serial:///dev/pts/N:BAUD")
    parser.add_argument("--serial-baud", type=int, default=57600,
                        help="with --serial-pty: bytes pass at BAUD/10 per second each way (default 57600, a "
                        "telemetry radio; 921600 for USB)")
    parser.add_argument("--origin", choices=("per-vehicle", "scenario"), default="per-vehicle",
                        help="where each vehicle's local NED frame has its origin: its own start, as a real PX4 "
                        "(default), or the scenario's corner for all (LOCAL_POSITION_NED in world metres)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--stats-json", type=Path, default=None, help="write run statistics here on exit")
    add_zenoh_arguments(parser)


def _stats(server, wall_s: float, cpu_s: float) -> dict:
    from collections import Counter

    from sitl_bridge.autopilot import telemetry as tm

    position_counts = [vio.sent_by_msgid[tm.GLOBAL_POSITION_INT] for vio in server.vehicles]
    return {
        "vehicles": server.fleet.n,
        "sim_time_s": server.sim_time_s,
        "wall_time_s": wall_s,
        "cpu_time_s": cpu_s,
        "speed": server.config.speed,
        "real_time_factor": server.real_time_factor(),
        "ticks": server.ticks,
        "lag_resets": server.lag_resets,
        "position_messages_min": min(position_counts),
        "crashes": server.fleet.crashes,
        "radar_published": server.publisher.radar_published if server.publisher else 0,
        "world_published": server.publisher.world_published if server.publisher else 0,
        "rejected_input": dict(server.rejects()),
        "datagrams_received": sum(link.datagrams_received for vio in server.vehicles for link in vio.links),
        "frames_decoded": sum(d.frames_ok for vio in server.vehicles for d in vio.decoders.values()),
        "ignored_input": dict(sum((Counter(vio.handler.ignored) for vio in server.vehicles), Counter())),
        "uav_failures": [record.as_dict() for record in server.fleet.failure_records],
    }


def _open_feed(args: argparse.Namespace, world, rng):
    """The zenoh publisher of radar and world truth, or None without --swarm-id."""
    if args.swarm_id is None or world is None:
        return None, None
    from sitl_bridge.bus.session import SwarmFeed
    from sitl_bridge.commands.zenoh_options import zenoh_config_from_args
    from sitl_bridge.sitl.radar import WorldPublisher

    feed = SwarmFeed(args.swarm_id, config=zenoh_config_from_args(args)).open()
    radar_hz = args.radar_hz if args.radar_hz is not None else 1.0 / world.step_s
    return feed, WorldPublisher(feed, world, rng, radar_hz=radar_hz, world_hz=args.world_hz)


def _signing(args: argparse.Namespace) -> tuple[bytes | None, Path | None]:
    """The signing key and state path of --signing-key / --signing-state (errors name the file)."""
    if args.signing_key is None:
        if args.signing_state is not None:
            raise ValueError("--signing-state needs --signing-key")
        return None, None
    from sitl_bridge.mavlink.signing import read_key_file
    from sitl_bridge.mavlink.signing_session import default_state_path

    return read_key_file(args.signing_key), args.signing_state or default_state_path(args.signing_key, "sitl")


def _planned_failures(scenario, world, world_rng, n: int) -> tuple:
    """The scenario's failure plan for ``n`` vehicles (:mod:`sitl_bridge.sitl.failures`): the
    world's own; without a world (--no-obstacles) the plan a world of this seed would draw."""
    from sitl_bridge.sitl.failures import planned_failures
    from sitl_bridge.sitl.world_truth import ScenarioWorld

    if scenario.attrition is None:
        return ()
    plan_world = world if world is not None else ScenarioWorld(scenario, world_rng)
    failures = planned_failures(scenario, plan_world.failure_steps(), n)
    for f in failures:
        log.info("planned failure: vehicle %d (sysid %d) at scenario step %d, t=%.1f s", f.uav, f.uav + 1, f.step,
                 f.time_s)
    return failures


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from sim.scenario import load_scenario
    from sitl_bridge.sitl.fleet import FleetConfig
    from sitl_bridge.sitl.server import ServerConfig, SitlServer

    scenario = load_scenario(args.scenario)
    world_rng, radar_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(args.seed).spawn(2))
    world = None
    if not args.no_obstacles:
        from sitl_bridge.sitl.world_truth import ScenarioWorld

        world = ScenarioWorld(scenario, world_rng)
    n = args.vehicles if args.vehicles is not None else scenario.n_uav
    signing_key, signing_state = _signing(args)
    config = ServerConfig(
        fleet=FleetConfig(scenario, n, ready_after_s=args.ready_after, battery_drain_pct_per_min=args.battery_drain,
                          origin=args.origin,
                          autopilot=args.autopilot, failures=_planned_failures(scenario, world, world_rng, n)),
        speed=args.speed, rate_hz=args.rate_hz, bind_host=args.bind_host, bind_base_port=args.bind_base_port,
        target_host=args.target_host, base_port=args.base_port,
        gcs=parse_udp_address(args.gcs) if args.gcs else None, gcs_bind_base_port=args.gcs_bind_base_port,
        tlog_dir=args.tlog_dir, clock_epoch_unix_s=args.clock_epoch,
        signing_key=signing_key, signing_state_path=signing_state,
        serial_baud=args.serial_baud if args.serial_pty else None,
    )
    feed, publisher = _open_feed(args, world, radar_rng)
    try:
        server = SitlServer(config, world=world, publisher=publisher)
    except BaseException:
        if feed is not None:
            feed.close()
        raise
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: server.stop())
    local = server.addresses()
    print(f"swarmsearch sitl: {n} {args.autopilot} vehicles of scenario '{scenario.name}' at speed {args.speed:g}; "  # noqa: T201
          f"vehicle 1 (sysid 1) on udp {local[0][0]}:{local[0][1]} -> "
          f"{args.target_host}:{args.base_port}{' (MAVLink 2 signed)' if signing_key else ''}", flush=True)
    for vio in server.vehicles:
        for link in vio.links[1:]:
            if hasattr(link, "device"):
                print(f"swarmsearch sitl: vehicle {vio.ap.config.sysid} serial port {link.device} at "  # noqa: T201
                      f"{args.serial_baud} baud", flush=True)
    wall0, cpu0 = time.monotonic(), time.process_time()
    try:
        server.serve(args.duration)
    finally:
        wall_s, cpu_s = time.monotonic() - wall0, time.process_time() - cpu0
        stats = _stats(server, wall_s, cpu_s)
        server.log_stats(logging.WARNING if server.rejects() else logging.INFO)
        server.close()
        if feed is not None:
            feed.close()
        if args.stats_json is not None:
            args.stats_json.write_text(json.dumps(stats, indent=2))
    return 0
