"""``swarmsearch bench search``: rows per scenario, team size, seed and policy; resumable output."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl_bridge.cli import main

REPO = Path(__file__).resolve().parents[3]


def _search(out: Path, *extra: str) -> int:
    return main(["bench", "search", "--scenario", "paper", "--policy", "lawnmower", "--policy", "paper",
                 "--seeds", "0,1", "--episodes", "3", "--n-envs", "3", "--out", str(out), *extra])


def test_rows_tables_and_refusals_by_team_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _search(tmp_path, "--uavs", "4,2") == 0
    rows = json.loads((tmp_path / "search.json").read_text())["rows"]
    assert len(rows) == 2 * 2 * 2, "team sizes x seeds x policies"
    flown = [r for r in rows if r["uavs"] == 4]
    assert all("summary" in r and r["summary"]["episodes"] == 3 for r in flown)
    # the paper artifact is built for its 4 UAVs: at 2 it is refused, with the reason kept
    refused = [r for r in rows if r["uavs"] == 2 and r["policy"] == "paper"]
    assert len(refused) == 2 and all("4 UAVs" in r["refused"] for r in refused)
    assert all("summary" in r for r in rows if r["uavs"] == 2 and r["policy"] == "lawnmower")
    markdown = (tmp_path / "search.md").read_text()
    assert "## paper-4uav, 4 UAVs" in markdown and "## paper-2uav, 2 UAVs" in markdown
    assert "| seed 0 | seed 1 |" in markdown and "n/a, paper:" in markdown
    assert markdown.strip() in capsys.readouterr().out


def test_a_second_run_keeps_the_rows_it_has(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    assert _search(tmp_path, "--seeds", "0") == 0
    first = json.loads((tmp_path / "search.json").read_text())["rows"]
    caplog.set_level("INFO")
    assert _search(tmp_path) == 0  # seeds 0 and 1: only seed 1 runs
    rows = json.loads((tmp_path / "search.json").read_text())["rows"]
    assert rows[:2] == first and [r["seed"] for r in rows[2:]] == [1, 1]
    assert sum("kept" in m for m in caplog.messages) == 2


def test_a_refused_row_is_tried_again_on_the_next_run(tmp_path: Path) -> None:
    policy = tmp_path / "later.npz"  # not there on the first run
    args = ["bench", "search", "--scenario", "paper", "--policy", str(policy), "--seeds", "0", "--episodes", "3",
            "--n-envs", "3", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    (row,) = json.loads((tmp_path / "out" / "search.json").read_text())["rows"]
    assert "no such policy file" in row["refused"]
    policy.write_bytes((REPO / "policy" / "artifacts" / "paper.npz").read_bytes())
    assert main(args) == 0
    (row,) = json.loads((tmp_path / "out" / "search.json").read_text())["rows"]  # replaced, not added
    assert "refused" not in row and row["summary"]["episodes"] == 3


def test_a_foreign_results_file_is_refused_and_left_alone(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "search.json").write_text("[1, 2]")
    assert _search(tmp_path) == 2
    assert "search.json: not a search benchmark file" in capsys.readouterr().err
    assert (tmp_path / "search.json").read_text() == "[1, 2]"
