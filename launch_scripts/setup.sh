#!/usr/bin/env bash
# Create .venv in the repository and install swarmsearch with its training, dev and web extras;
# as root, also install Debian's chromium when it is missing (the web page's browser tests use it
# headless; without it they skip). Idempotent: re-runs the pip install only when pyproject.toml
# changed since the last set-up.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
python="${PYTHON:-python3}"
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "setup.sh: installing chromium (headless browser for tests/sitl_bridge/web)" >&2
  export DEBIAN_FRONTEND=noninteractive
  if ! { apt-get update -qq && apt-get install -y -qq chromium; } >/dev/null; then
    echo "setup.sh: could not install chromium: the browser tests will skip" >&2
  fi
fi
stamp=".venv/.swarmsearch-setup"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x .venv/bin/swarmsearch ]; then
  exit 0
fi
if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
  echo "setup.sh: Python >= 3.10 is required (found $("$python" --version 2>&1))" >&2
  exit 1
fi
echo "setup.sh: creating .venv and installing swarmsearch[train,dev,web] (torch takes a few minutes)" >&2
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[train,dev,web]"
echo "$want" > "$stamp"
echo "setup.sh: ready (.venv/bin/swarmsearch)" >&2
