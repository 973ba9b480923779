"""Building the ``swarmsearch`` parser (every command's ``--help``, and the start of every
process the CLI launches: server, agents, relay) loads no heavy library: those load when a
command runs. A fresh interpreter, so nothing imported by other tests hides a regression."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "matplotlib", "scipy", "filterpy", "zenoh", "mavsdk", "numba", "onnxruntime", "websockets")


def test_building_the_parser_loads_no_heavy_library() -> None:
    code = ("import json, sys; from sitl_bridge.cli import build_parser; build_parser(); "
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(out.stdout) == []
