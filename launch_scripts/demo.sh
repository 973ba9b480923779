#!/usr/bin/env bash
# Set up if needed, then run the main job: for now a seeded baseline evaluation of the
# paper scenario (the swarm issue turns this into a full MAVLink + zenoh mission).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
launch_scripts/setup.sh
exec .venv/bin/swarmsearch eval --scenario paper --policy lawnmower --episodes 200 --seed 0 "$@"
