#!/usr/bin/env bash
# Create .venv in the repository and install swarmsearch with its training and dev extras.
# Idempotent: re-runs the install only when pyproject.toml changed since the last set-up.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
python="${PYTHON:-python3}"
stamp=".venv/.swarmsearch-setup"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x .venv/bin/swarmsearch ]; then
  exit 0
fi
if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
  echo "setup.sh: Python >= 3.10 is required (found $("$python" --version 2>&1))" >&2
  exit 1
fi
echo "setup.sh: creating .venv and installing swarmsearch[train,dev] (torch takes a few minutes)" >&2
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[train,dev]"
echo "$want" > "$stamp"
echo "setup.sh: ready (.venv/bin/swarmsearch)" >&2
