#!/usr/bin/env bash
# Run one search agent against a REAL autopilot (hardware in the loop), with safe defaults:
#   - a dry run unless you pass --arm: it connects, tracks, decides and logs setpoints, and
#     never arms, takes off or sends a setpoint;
#   - the vehicle is treated as real whatever the URL (--real-vehicle), so arming always
#     needs --arm;
#   - a geofence of HIL_GEOFENCE_M metres around home (default 50; the scenario box as well);
#   - the agent refuses to start when the vehicle's GPS fix or local position is more than
#     15 m (--max-home-offset-m) from where the scenario puts this UAV's start.
# usage: launch_scripts/hil_agent.sh --uav I --connect URL [--arm] [swarmsearch agent options]
#   e.g. launch_scripts/hil_agent.sh --uav 0 --scenario field.toml --policy paper \
#            --connect serial:///dev/ttyACM0:921600 --swarm-id field1 --zenoh-connect tcp/10.0.0.1:7447
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
arm=0
connect=""
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --arm) arm=1 ;;
    --connect) connect="${2:?--connect needs a URL}"; args+=("$1" "$2"); shift ;;
    --connect=*) connect="${1#--connect=}"; args+=("$1") ;;
    *) args+=("$1") ;;
  esac
  shift
done
if [ -z "$connect" ]; then
  echo "hil_agent.sh: --connect URL is required (e.g. serial:///dev/ttyACM0:921600 or udpin://0.0.0.0:14550)" >&2
  exit 2
fi
if [ "$arm" = 1 ]; then
  echo "hil_agent.sh: --arm given: the agent WILL arm, take off and fly the vehicle at $connect" >&2
  safety=(--arm)
else
  echo "hil_agent.sh: dry run (no --arm): nothing is armed or sent to $connect" >&2
  safety=(--dry-run)
fi
swarmsearch="${SWARMSEARCH:-$repo/.venv/bin/swarmsearch}"
exec "$swarmsearch" agent --real-vehicle "${safety[@]}" --geofence-m "${HIL_GEOFENCE_M:-50}" "${args[@]}"
