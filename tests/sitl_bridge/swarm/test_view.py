"""The ASCII view of ``swarmsearch view``: map glyphs land where the world truth puts things."""

from __future__ import annotations

import subprocess

import pytest

from sitl_bridge.bus.messages import ObstacleTruth, TargetTruth, TeamMessage, VehicleTruth, WorldMessage
from sitl_bridge.swarm.asciimap import render_frame, render_map, render_table
from sitl_bridge.swarm.watch import SwarmSnapshot
from tests.harness.swarm_harness import REPO, swarm_cli


def _snapshot() -> SwarmSnapshot:
    world = WorldMessage(
        stamp_s=100.0,
        vehicles=(VehicleTruth(0, (5.0, 5.0, -20.0), (4.0, 0.0, 0.0)), VehicleTruth(11, (95.0, 95.0, -20.0),
                                                                                   (0.0, 3.0, 0.0))),
        obstacles=(ObstacleTruth((50.0, 50.0, -15.0), (0.0, 0.0, 0.0), 10.0),),
        targets=(TargetTruth((95.0, 5.0, -15.0), True), TargetTruth((5.0, 95.0, -15.0), False)),
    )
    team = {0: TeamMessage(0, 3, 100.0, (5.0, 5.0, -20.0), (4.0, 0.0, 0.0), "searching")}
    return SwarmSnapshot(world, team, 1, 1, {})


def test_map_puts_each_thing_in_its_cell() -> None:
    lines = render_map(_snapshot(), space_m=(100.0, 100.0), width=10, height=10)
    assert len(lines) == 12 and lines[0] == lines[-1] == "+" + "-" * 10 + "+"
    rows = [line[1:-1] for line in lines[1:-1]]  # rows[0] is the north edge
    assert rows[9][0] == "0"  # UAV 0 at 5 m north, 5 m east: bottom-left
    assert rows[0][9] == "b"  # UAV 11 top-right (glyphs 0-9 then a-z)
    assert rows[0][0] == "*"  # found target: 95 m north, 5 m east
    assert rows[9][9] == "T"  # target not found yet: 5 m north, 95 m east
    assert rows[5][5] == "#" and rows[4][4] == "#" and rows[2][2] == " "  # a 10 m obstacle at the centre


def test_table_and_frame_name_status_position_and_knowledge() -> None:
    table = render_table(_snapshot())
    assert table[1].split()[:6] == ["0", "searching", "5.0", "5.0", "20.0", "4.0"]
    assert table[2].split()[:2] == ["11", "(silent)"]
    frame = render_frame(_snapshot(), "demo", space_m=(100.0, 100.0), width=20, height=10)
    assert frame.splitlines()[0].startswith("swarm demo: targets found 1/2, 2 UAVs, 1 obstacles")


@pytest.mark.network
def test_view_once_without_a_swarm_says_why_and_fails() -> None:
    result = subprocess.run(swarm_cli("view", "--swarm-id", "nobody-here", "--once", "--wait-s", "1",
                                      "--no-multicast", "--zenoh-listen", "tcp/127.0.0.1:0"),
                            cwd=REPO, check=False, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "no world truth on swarmsearch/nobody-here/world" in result.stderr
