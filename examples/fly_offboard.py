"""Fly one vehicle in OFFBOARD with the project's autopilot link (MAVSDK, or pymavlink).

Connect, arm, take off, then stream a velocity setpoint north until the vehicle has flown
``--north-m`` metres, and hold. Prints one JSON line: altitude, metres flown, final mode.

    swarmsearch sitl --scenario paper --vehicles 1          # a simulated PX4 on UDP 14540
    python examples/fly_offboard.py --connect udpin://0.0.0.0:14540
"""

import argparse
import json
import time

from sitl_bridge.links import BACKENDS, ensure_airborne, open_link

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--connect", default="udpin://0.0.0.0:14540", help="autopilot URL")
parser.add_argument("--backend", choices=BACKENDS, default="mavsdk")
parser.add_argument("--altitude-m", type=float, default=20.0, help="take-off altitude above home")
parser.add_argument("--north-m", type=float, default=10.0, help="distance to fly north at 2 m/s")
args = parser.parse_args()

with open_link(args.backend, args.connect, connect_timeout_s=30.0) as link:
    link.wait_healthy(30.0)
    ensure_airborne(link, args.altitude_m)            # arm and take off unless already flying
    start = link.telemetry().position_ned_m
    link.start_offboard((0.0, 0.0, 0.0))               # OFFBOARD needs a setpoint stream first
    link.set_velocity_ned(2.0, 0.0, 0.0)               # the link keeps streaming it
    deadline = time.monotonic() + 60.0
    while link.telemetry().position_ned_m[0] - start[0] < args.north_m and time.monotonic() < deadline:
        time.sleep(0.1)
    link.hold()
    now = link.telemetry()
flown = {"altitude_m": round(-float(now.position_ned_m[2]), 2),
         "north_m": round(float(now.position_ned_m[0] - start[0]), 2), "mode": now.flight_mode}
print(json.dumps(flown))  # noqa: T201 - the example's output
