#!/usr/bin/env bash
# Fly a simulated swarm: set up if needed, then `swarmsearch swarm` with these arguments
# (e.g. `launch_scripts/swarm.sh --scenario paper --speed 4 --out runs/swarm-paper`).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
launch_scripts/setup.sh
exec .venv/bin/swarmsearch swarm "$@"
