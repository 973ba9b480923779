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


def _edge_snapshot() -> SwarmSnapshot:
    """The paper scenario's case: targets on the box's north edge (north 130 m of 130 m)."""
    world = WorldMessage(
        stamp_s=1.0,
        vehicles=(VehicleTruth(0, (0.0, 0.0, -20.0), (0.0, 0.0, 0.0)), VehicleTruth(1, (130.0, 130.0, -20.0),
                                                                                  (0.0, 0.0, 0.0))),
        obstacles=(),
        targets=(TargetTruth((130.0, 20.0, -15.0), False), TargetTruth((130.0, 65.0, -15.0), True),
                 TargetTruth((65.0, 130.0, -15.0), False)),
    )
    return SwarmSnapshot(world, {}, 1, 0, {})


@pytest.mark.parametrize("space_m", [(130.0, 130.0), None], ids=["scenario-box", "extent-of-the-content"])
def test_things_exactly_on_the_edges_are_drawn(space_m: tuple[float, float] | None) -> None:
    lines = render_map(_edge_snapshot(), space_m=space_m, width=13, height=13)
    rows = [line[1:-1] for line in lines[1:-1]]
    assert rows[0][2] == "T" and rows[0][6] == "*"  # north edge: the top row
    assert rows[6][12] == "T"  # east edge: the last column
    assert rows[12][0] == "0" and rows[0][12] == "1"  # the corners
    text = "\n".join(rows)
    assert text.count("T") == 2 and text.count("*") == 1


def test_things_outside_the_box_are_left_out() -> None:
    rows = [line[1:-1] for line in render_map(_edge_snapshot(), space_m=(100.0, 100.0), width=10, height=10)[1:-1]]
    text = "\n".join(rows)
    assert "T" not in text and "*" not in text and "1" not in text and rows[9][0] == "0"


def test_ctrl_c_ends_a_view_started_with_sigint_ignored(tmp_path) -> None:
    """A background job of a shell without job control starts with SIGINT ignored; the view
    installs its own handler, so SIGINT still ends it (as it ends the agents and the server)."""
    import signal
    import subprocess
    import sys

    from tests.harness.swarm_harness import REPO
    from tests.harness.waiting import wait_until

    view = f"exec {sys.executable} -m sitl_bridge view --swarm-id nobody-here --quiet --record {tmp_path / 'w.jsonl'}"
    proc = subprocess.Popen(["bash", "-c", f"trap '' INT; {view}"], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        wait_until((tmp_path / "w.jsonl").exists, 60, "the view to open its recording")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) in (0, 130)  # ended: at once (130) or from its loop (0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
