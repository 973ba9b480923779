"""``swarmsearch fuzz``: malformed MAVLink datagrams into the simulated autopilot or an agent link."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "fuzz the MAVLink ports of the simulated autopilot or of an agent link (seeded, 100,000 datagrams)"
DESCRIPTION = """Send malformed MAVLink datagrams (random bytes, truncated frames, wrong lengths
including 0, bad CRCs, unknown message ids, payload mutations with valid CRCs that reach the
handlers, and mixtures) into a target started for the run, and check that it survives:

  --target sitl   a swarmsearch sitl process with two vehicles; vehicle 1's port is flooded,
                  a client measures vehicle 2's telemetry rate before and during (within 10 %);
                  afterwards vehicle 2 takes off and flies, vehicle 1 still answers.
  --target agent  an agent's pymavlink link (its own process) listening where a vehicle sends;
                  its port is flooded, its GLOBAL_POSITION_INT rate must stay within 10 %;
                  afterwards it still flies the vehicle.

Reports datagrams per class, whether the target crashed, the rejects the target counted and the
telemetry rates; exit status 0 only if everything held.

examples:
  swarmsearch fuzz --target sitl
  swarmsearch fuzz --target agent --datagrams 200000 --seed 7 --json"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--target", choices=("sitl", "agent"), default="sitl", help="what to fuzz (default sitl)")
    parser.add_argument("--datagrams", type=int, default=100_000, help="datagrams to send (default 100000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the datagrams (default 0)")
    parser.add_argument("--rate", type=float, default=10_000.0, help="datagrams per second (default 10000)")
    parser.add_argument("--baseline", type=float, default=5.0,
                        help="seconds of telemetry measured before the flood (default 5)")
    parser.add_argument("--no-flight", action="store_true", help="skip the flight after the flood")
    parser.add_argument("--workdir", type=Path, default=None, help="keep the processes' logs here")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.tools.fuzz.campaign import FuzzOptions, print_report, run_fuzz

    options = FuzzOptions(target=args.target, datagrams=args.datagrams, seed=args.seed, rate_hz=args.rate,
                          baseline_s=args.baseline, fly_after=not args.no_flight)
    report = run_fuzz(options, args.workdir)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))  # noqa: T201
    else:
        print_report(report)
    return 0 if report.ok else 1
