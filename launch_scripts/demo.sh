#!/usr/bin/env bash
# The first command to run: set up what is missing (.venv, swarmsearch and its extras), then
# fly the paper scenario's swarm with the shipped policy: one simulated PX4-like autopilot
# per UAV over MAVLink, one agent process per UAV sharing what it knows over zenoh. Prints
# where the mission report and the trajectory pictures are. Extra arguments go to
# `swarmsearch swarm` (e.g. `--speed 1` for real time, `--out DIR`).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
launch_scripts/setup.sh
out="${DEMO_OUT:-runs/demo-paper}"
status=0
.venv/bin/swarmsearch swarm --scenario paper --policy paper --speed 4 --out "$out" "$@" || status=$?
echo
echo "demo: mission report    $repo/$out/report.json"
for png in trajectories_3d.png trajectories_top.png; do
  [ -f "$out/$png" ] && echo "demo: picture           $repo/$out/$png"
done
echo "demo: logs and tlogs    $repo/$out/"
exit "$status"
