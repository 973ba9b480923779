"""``swarmsearch bench swarm``: what one machine holds in real time, team size by team size (issue 15).

For each size N of ``--uavs``, the whole swarm as deployed: the autopilot server and one agent
process per UAV (:func:`sitl_bridge.swarm.launcher.run_swarm`, ``--vehicles N``), at speed 1,
each agent searching ``--seconds`` (its ``--max-mission-s``). From the run's report
(:mod:`sitl_bridge.swarm.realtime`): per-agent decision latency p50/p99 (the worst agent's)
over the swarm window, while every agent flies (from the last agent's first decision to the
first orderly end: the agents that end first tear their processes down beside the others on the
same cores; the whole run's p99 is reported beside it), the slowest setpoint stream at the
vehicles (tlogs), CPU fraction per agent (its own ``getrusage`` over its search) and of the
server (``/proc`` samples, second half of the run), RSS per agent, the bus's team-message
latency p50/p99 (publish stamp to receive stamp, both on the swarm clock) and largest gap
between two messages of a peer, and ``holds_real_time``.
``largest_realtime_uavs`` is the largest N that held. Every size is checked against the
scenario's starts and the open-files limit before the first run starts.

The default scenario is ``swarm32`` (32 starts) flown with ``--policy lawnmower`` (the
baseline's lanes through the agent's decision path; ``--policy large-teams`` is the learned
policy for any team size, which flies them as the lawnmower does). A size N below a shipped scenario's
starts flies that scenario laid out for N (``swarm32-4uav``: :func:`sim.scenario.team_layout_name`,
N starts spread along its row), so the N agents plan their lanes over the whole space, as a
team of N would; a scenario file has no such layout and flies its first N starts (the agents
then plan over all its starts: a warning says so). More UAVs than a scenario has starts: its
team layout's name, ``--scenario swarm32-64uav``.
``--agent-nice N`` runs the agents N nice steps below the server (their sessions' scheduling
groups too: :meth:`sitl_bridge.swarm.processes.ProcessGroupSet.start`).
The machine's load during the run is reported (``os.getloadavg`` before and after each size):
on a shared machine, figures are upper bounds of the swarm's own cost.

With ``--out DIR`` the result so far is written to ``DIR/bench_swarm.json`` after every size.
Ctrl-C (or SIGTERM) stops the swarm flying now, in order, and the bench with it: the sizes not
flown yet are not started, the result says ``"interrupted": true`` with the sizes done (the
interrupted one among them, its ``stop_reason`` saying so), and the exit status is 130.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HELP = "swarm figures: real-time decision latency, setpoint rate, CPU and RSS per agent, bus latency per team size"
DESCRIPTION = """Fly the whole swarm (server + one agent process per UAV) at real time for each team size
and report whether it held: every agent's decision p99 <= 20 ms while the whole swarm flies
(decision_window_s; the whole run's p99 is decision_ms_p99_worst_whole_run) and every
vehicle's setpoints >= 95 % of 20 Hz.

examples:
  swarmsearch bench swarm --uavs 4,8 --seconds 20 --json
  swarmsearch bench swarm --uavs 4,8,16,32 --seconds 60 --json
  swarmsearch bench swarm --scenario large --policy large --uavs 8 --seconds 60
  swarmsearch bench swarm --policy large-teams --uavs 8,16,32   # the learned policy for any team size
  swarmsearch bench swarm --scenario swarm32-64uav --uavs 64 --seconds 30   # swarm32 laid out for 64
  swarmsearch bench swarm --uavs 16,32 --agent-nice 5   # the simulated vehicles before the agents
  swarmsearch bench swarm --uavs 16,32 --bus router   # every agent one zenoh link, to a local router
  swarmsearch bench swarm --uavs 4,8,16,32 --out runs/bench-swarm   # runs/bench-swarm/bench_swarm.json

With --out, DIR/bench_swarm.json holds the result so far after every size, and each size's run
(report.json, agent logs, tlogs) is kept in DIR/uavsN. Ctrl-C stops the size flying now and the
whole bench: the sizes done are reported with "interrupted": true, exit status 130."""

log = logging.getLogger(__name__)
#: Wall seconds allowed per UAV for start-up on top of the launcher's allowance (imports on few cores).
STARTUP_S_PER_UAV = 4.0
#: Exit status of a bench stopped by Ctrl-C or SIGTERM (the shell's 128 + SIGINT).
EXIT_INTERRUPTED = 130
RESULT_FILE = "bench_swarm.json"


def parse_sizes(text: str) -> list[int]:
    """``"4,8,16"`` -> [4, 8, 16]; raises ValueError naming ``--uavs`` for anything else."""
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ValueError(f"--uavs {text!r}: give team sizes separated by commas, e.g. 4,8,16,32") from None
    if not sizes or any(n < 1 for n in sizes):
        raise ValueError(f"--uavs {text!r}: team sizes must be integers >= 1")
    return sizes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--uavs", default="4,8,16,32", help="team sizes, comma separated (default 4,8,16,32)")
    parser.add_argument("--seconds", type=float, default=60.0, help="search seconds per agent and size (default 60)")
    parser.add_argument("--scenario", default="swarm32", help="scenario with enough starts (default swarm32)")
    parser.add_argument("--policy", default="lawnmower",
                        help="policy name or path, or lawnmower (default lawnmower: any team size)")
    parser.add_argument("--backend", choices=("mavsdk", "pymavlink"), default="mavsdk",
                        help="the agents' MAVLink client (default mavsdk)")
    parser.add_argument("--agent-nice", type=int, default=0, metavar="N",
                        help="run the agents N nice steps below the server (0-19; default 0: the same priority)")
    from sitl_bridge.swarm.bus_topology import BUS_HELP, BUS_TOPOLOGIES

    parser.add_argument("--bus", choices=BUS_TOPOLOGIES, default="peer", help=BUS_HELP)
    parser.add_argument("--agent-wave", type=int, default=None, metavar="N",
                        help="start each size's agents N at a time (0: all at once; default: all at once up to 16 "
                        "UAVs, else 8 at a time: sitl_bridge/swarm/agent_waves.py)")
    parser.add_argument("--out", type=Path, default=None,
                        help="keep each run's files and bench_swarm.json here (default: a temp dir)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def preflight(scenario_name: str, sizes: list[int]) -> None:
    """Every size fits the scenario's starts and the open-files limit; raises before any run."""
    from sim.scenario import load_scenario
    from sitl_bridge.swarm.preflight import check_open_files, check_team_size

    scenario = load_scenario(scenario_name)
    for n in sizes:
        check_team_size(n, scenario.n_uav, scenario.name, flag="--uavs")
    check_open_files(max(sizes))


def size_scenario(name: str, n: int) -> str:
    """The scenario a team of ``n`` flies for the bench's ``name`` (see the module docstring)."""
    from sim.scenario import load_scenario, team_layout_name

    if load_scenario(name).n_uav == n:
        return name
    laid_out = f"{name}-{n}uav"
    if team_layout_name(laid_out) is not None:
        return laid_out
    log.warning("%s has no team layout for %d UAVs: they fly its first %d starts and plan their lanes over all "
                "of its UAVs", name, n, n)
    return name


def run_size(n: int, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """One swarm of ``n`` UAVs at real time; the figures of its report."""
    from sitl_bridge.swarm.launcher import STARTUP_ALLOWANCE_S, SwarmConfig, run_swarm

    load_before = os.getloadavg()
    wall0 = time.monotonic()
    scenario = size_scenario(args.scenario, n)
    report = run_swarm(SwarmConfig(
        scenario=scenario, vehicles=n, policy=args.policy, speed=1.0, out_dir=out, backend=args.backend,
        plots=False, progress_tty=False, agent_verbose=1, agent_nice=args.agent_nice, agent_wave=args.agent_wave,
        bus=args.bus,
        timeout_s=args.seconds + STARTUP_ALLOWANCE_S + STARTUP_S_PER_UAV * n,
        agent_extra_args=("--max-mission-s", f"{args.seconds:g}")))
    rt = report["real_time"]
    return {"uavs": n, "scenario": scenario, **rt, "collisions": report["collisions"],
            "agents_failed": report["agents_failed"],
            "stop_reason": report["run"]["stop_reason"], "wall_s": time.monotonic() - wall0,
            "loadavg_1min_before": load_before[0], "loadavg_1min_after": os.getloadavg()[0],
            "out_dir": str(out)}


def _result(args: argparse.Namespace, runs: list[dict[str, Any]], interrupted: bool) -> dict[str, Any]:
    held = [r["uavs"] for r in runs if r["holds_real_time"]]
    return {"scenario": args.scenario, "policy": args.policy, "seconds": args.seconds, "cpu_count": os.cpu_count(),
            "largest_realtime_uavs": max(held) if held else 0, "interrupted": interrupted, "sizes": runs}


def run(args: argparse.Namespace) -> int:
    sizes = parse_sizes(args.uavs)
    if not 0 <= args.agent_nice <= 19:
        raise ValueError(f"--agent-nice {args.agent_nice}: give a nice increment from 0 to 19")
    from sitl_bridge.swarm.agent_waves import wave_size

    wave_size(args.agent_wave, max(sizes))  # a bad --agent-wave: its error before any run
    preflight(args.scenario, sizes)
    from policy.atomic import atomic_write
    from sitl_bridge.swarm.launcher import was_interrupted

    runs: list[dict[str, Any]] = []
    interrupted = False
    # run_swarm prints its one-line banner on stdout: keep stdout for the result alone
    with tempfile.TemporaryDirectory(prefix="bench-swarm-") as tmp, contextlib.redirect_stdout(sys.stderr):
        root = args.out or Path(tmp)
        for n in sizes:
            runs.append(run_size(n, args, root / f"uavs{n}"))
            log.info("%d UAVs: holds_real_time=%s p99=%s", n, runs[-1]["holds_real_time"],
                     runs[-1]["decision_ms_p99_worst"])
            interrupted = was_interrupted(runs[-1]["stop_reason"])
            if args.out is not None:
                data = json.dumps(_result(args, runs, interrupted), default=float, indent=1).encode()
                atomic_write(args.out / RESULT_FILE, lambda handle: handle.write(data))  # noqa: B023 (written at once)
            if interrupted:
                log.warning("bench swarm interrupted during %d UAVs: %s not flown", n,
                            ", ".join(str(m) for m in sizes[len(runs):]) or "no size left")
                break
    result = _result(args, runs, interrupted)
    if args.json:
        print(json.dumps(result, default=float))  # noqa: T201
    else:
        for r in runs:
            print(f"{r['uavs']:3d} UAVs: holds_real_time={r['holds_real_time']} "  # noqa: T201
                  f"decision p50/p99 {r['decision_ms_p50_worst']}/{r['decision_ms_p99_worst']} ms "
                  f"(whole run p99 {r['decision_ms_p99_worst_whole_run']} ms), "
                  f"setpoints {r['setpoint_hz_slowest']} Hz, agent CPU max {r['agent_cpu_fraction_max']}, "
                  f"server CPU {r['server_cpu_fraction']}, RSS max {r['agent_rss_mb_max']} MB, "
                  f"bus p50/p99 {r['bus_latency_ms_p50_worst']}/{r['bus_latency_ms_p99_worst']} ms")
        print(f"largest_realtime_uavs {result['largest_realtime_uavs']}"  # noqa: T201
              + (" (interrupted)" if interrupted else ""))
    return EXIT_INTERRUPTED if interrupted else 0
