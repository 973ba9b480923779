#!/usr/bin/env bash
# Set up if needed, lint, then run the test suite. Extra arguments go to pytest
# (e.g. `launch_scripts/test.sh -m slow` for the slow suites, `-k tracker`).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
launch_scripts/setup.sh
.venv/bin/ruff check .
exec .venv/bin/python -m pytest "$@"
