"""``swarmsearch bench train --json``: the shape of the result (keys and types, not speed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl_bridge.cli import main


def test_bench_train_reports_each_algorithm_with_its_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "train", "--scenario", "paper", "--algo", "ppo", "--algo", "paper", "--max-seconds", "2",
               "--eval-episodes", "8", "--out", str(tmp_path), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scenario"] == "paper" and sorted(report["algos"]) == ["paper", "ppo"]
    for algo, fig in report["algos"].items():
        assert fig["stopped_because"] == "time budget", "2 s reaches neither 99 % nor the variance rule"
        assert fig["wall_s"] >= 2.0 and fig["uav_steps"] > 0 and fig["uav_steps_per_s"] > 0
        assert fig["reached_0.99_in_training"] is None
        assert fig["greedy_evaluation"]["episodes"] == 8
        assert 0.0 <= fig["greedy_evaluation"]["success_rate"] <= 1.0
        assert (tmp_path / algo / "policy.npz").is_file() and (tmp_path / algo / "metrics.csv").is_file()
    assert report["machine"]["cpus"] >= 1
