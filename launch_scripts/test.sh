#!/usr/bin/env bash
# Set up if needed, lint, type-check, then run the test suite. Extra arguments go to pytest
# (e.g. `launch_scripts/test.sh -m slow` for the slow suites, `-k tracker`).
# Without arguments the default suite runs (slow suites deselected); under CI (CI=true) the
# slow suites run too, in the same pytest session; the heavy ones (32-UAV bench, 30-minute soak: a quiet machine) only with `-m heavy`.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
launch_scripts/setup.sh
.venv/bin/ruff check .
.venv/bin/mypy  # type-checks sim, policy and sitl_bridge ([tool.mypy] in pyproject.toml)
if [ "$#" -eq 0 ] && [ "${CI:-}" = "true" ]; then
  set -- -m "not heavy"
fi
exec .venv/bin/python -m pytest "$@"
