"""Publish radar scans the way a real radar driver would: the bus's own publisher validates
each ``swarmsearch.radar/1`` message before it goes out on ``swarmsearch/<swarm-id>/uav/<i>/radar``.

Each scan reports one obstacle (with Doppler velocity and size) and one target, in local
NED metres around the scenario's home, stamped with the swarm clock (here: this host's).

    python examples/publish_radar.py --swarm-id field1 --uav 0 --zenoh-connect tcp/10.0.0.1:7447
"""

import argparse
import time

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.messages import RadarDetection, RadarMessage
from sitl_bridge.bus.session import SwarmFeed

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--swarm-id", default="default")
parser.add_argument("--uav", type=int, default=0, help="the UAV whose radar this is")
parser.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
parser.add_argument("--scans", type=int, default=20, help="how many scans to send")
parser.add_argument("--period-s", type=float, default=0.5, help="seconds between scans (a scenario step)")
args = parser.parse_args()

config = zenoh_config(connect=args.zenoh_connect, multicast_scouting=not args.zenoh_connect)
with SwarmFeed(args.swarm_id, config=config) as feed:
    for _ in range(args.scans):
        obstacle = RadarDetection("obstacle", (70.0, 60.0, -25.0), 0.5, vel_ned_m_s=(0.0, 2.0, 0.0),
                                  vel_sigma_m_s=0.4, radius_m=5.0, sensor_id=7)
        target = RadarDetection("target", (130.0, 20.0, -15.0), 0.5)
        size = feed.publish_radar(RadarMessage(stamp_s=time.time(), uav=args.uav, detections=(obstacle, target)))
        print(f"sent a scan of 2 detections ({size} bytes)", flush=True)  # noqa: T201
        time.sleep(args.period_s)
