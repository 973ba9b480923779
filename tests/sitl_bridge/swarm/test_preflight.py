"""Bad input to a swarm run: one clear error before anything is started (issue 15)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl_bridge.swarm.preflight import PreflightError, check_team_size, open_files_needed
from tests.harness.swarm_harness import REPO


def test_a_team_larger_than_the_starts_is_refused_naming_the_flag_and_the_starts() -> None:
    with pytest.raises(PreflightError, match=r"--uavs 33: scenario 'swarm32' has 32 UAV starts"):
        check_team_size(33, 32, "swarm32", flag="--uavs")
    check_team_size(32, 32, "swarm32")
    with pytest.raises(PreflightError, match=r"laid out for the team: --scenario swarm32-64uav\)"):
        check_team_size(64, 32, "swarm32")
    with pytest.raises(PreflightError, match=r"e\.g\. swarm32\)$"):  # no layout of a file's scenario to offer
        check_team_size(9, 8, "my-own-world")


def test_bench_swarm_flies_a_smaller_team_over_the_whole_space() -> None:
    """4 UAVs of swarm32 fly swarm32-4uav (their lanes span the space), 32 the scenario itself."""
    from sitl_bridge.tools.bench.swarm_bench import size_scenario

    assert size_scenario("swarm32", 4) == "swarm32-4uav" and size_scenario("swarm32", 32) == "swarm32"


def _cli(*args: str, prefix: str = "") -> subprocess.CompletedProcess:
    cmd = f"{prefix}exec {sys.executable} -m sitl_bridge " + " ".join(args)
    return subprocess.run(["bash", "-c", cmd], check=False, cwd=REPO, capture_output=True, text=True, timeout=120)


def test_bench_swarm_refuses_a_size_beyond_the_scenario_before_the_first_run(tmp_path: Path) -> None:
    out = _cli("bench", "swarm", "--uavs", "4,33", "--seconds", "5", "--out", str(tmp_path / "b"))
    assert out.returncode == 2
    assert "--uavs 33: scenario 'swarm32' has 32 UAV starts" in out.stderr
    assert not (tmp_path / "b").exists()  # not even the 4-UAV run started


def test_bench_swarm_refuses_a_nice_increment_outside_0_to_19(tmp_path: Path) -> None:
    out = _cli("bench", "swarm", "--uavs", "4", "--agent-nice", "25", "--out", str(tmp_path / "b"))
    assert out.returncode == 2 and "--agent-nice 25: give a nice increment from 0 to 19" in out.stderr
    assert not (tmp_path / "b").exists()


def test_a_team_layout_name_gives_bench_swarm_the_starts_it_lacks(tmp_path: Path) -> None:
    """``swarm32-64uav`` has 64 starts, so 64 UAVs pass the check ``swarm32`` refuses."""
    out = _cli("bench", "swarm", "--scenario", "swarm32-64uav", "--uavs", "65", "--out", str(tmp_path / "b"))
    assert out.returncode == 2 and "--uavs 65: scenario 'swarm32-64uav' has 64 UAV starts" in out.stderr


def test_swarm_refuses_more_vehicles_than_starts(tmp_path: Path) -> None:
    out = _cli("swarm", "--scenario", "paper", "--vehicles", "5", "--out", str(tmp_path / "s"))
    assert out.returncode == 2 and "--vehicles 5: scenario 'paper' has 4 UAV starts" in out.stderr
    assert not (tmp_path / "s").exists()


def test_too_few_open_files_for_the_team_is_refused_before_anything_starts(tmp_path: Path) -> None:
    limit = open_files_needed(32) - 1  # a hard limit below the need: cannot be raised
    out = _cli("swarm", "--scenario", "swarm32", "--policy", "lawnmower", "--vehicles", "32", "--out",
               str(tmp_path / "s"), prefix=f"ulimit -n {limit} && ")
    assert out.returncode == 2, out.stderr
    assert f"this shell allows {limit}" in out.stderr and "ulimit -n" in out.stderr
    assert not (tmp_path / "s").exists()
    ok = _cli("bench", "swarm", "--uavs", "40", prefix=f"ulimit -n {open_files_needed(32)} && ")
    assert "--uavs 40" in ok.stderr  # the control: the team-size check still speaks first
