"""``swarmsearch swarm --autopilot ardupilot --backend pymavlink``: the paper scenario flown by
agents against the simulated ArduCopter personality (GUIDED velocity control), each vehicle
with its local origin at its own start (``--origin per-vehicle``, the server's default), so
the four vehicles' frames differ from each other and from the scenario's: the targets are found."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from sitl_bridge.swarm.tlogs import read_tlog
from tests.harness.swarm_harness import REPO, paper_policy, swarm_cli

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(600)]
SPEED = 2.0  # the paper mission in ~75 wall seconds, with margin for a loaded machine


def test_an_arducopter_swarm_finds_the_targets(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    out = tmp_path / "run"
    result = subprocess.run(swarm_cli("swarm", "--scenario", "paper", "--policy", policy, "--speed", str(SPEED),
                                      "--autopilot", "ardupilot", "--backend", "pymavlink", "--no-plots",
                                      "--out", str(out)),
                            cwd=REPO, check=False, capture_output=True, text=True, timeout=540)
    report = json.loads((out / "report.json").read_text())
    assert report["targets_found"] == report["targets_total"] > 0, result.stdout[-2000:]
    assert report["collisions"] == 0
    for i in range(4):
        tlog = read_tlog(out / "tlogs" / f"vehicle{i + 1}.tlog", i + 1)
        assert tlog.setpoints_received, f"vehicle {i + 1} got no GUIDED setpoints"
