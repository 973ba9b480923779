"""``swarmsearch scenario show`` prints the validated scenario and warns about a radio that leaves
every UAV deaf from step 0 (allowed: it is a valid experiment, but rarely the one meant)."""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import pytest

from sim.scenario import scenario_text
from sitl_bridge.cli import main


def _attrition_with_drop_prob(tmp_path: Path, drop_prob: float) -> Path:
    text, _ = scenario_text("attrition")
    text, n = re.subn(r"(?m)^drop_prob\s*=\s*[0-9.]+", f"drop_prob = {drop_prob}", text)
    assert n == 1, "attrition.toml has one [comm] drop_prob"
    path = tmp_path / "deaf.toml"
    path.write_text(text)
    return path


def test_show_warns_when_every_uav_is_deaf(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = _attrition_with_drop_prob(tmp_path, 1.0)
    with caplog.at_level(logging.WARNING):
        assert main(["scenario", "show", str(path)]) == 0
    assert json.loads(capsys.readouterr().out)["comm"]["drop_prob"] == 1.0
    assert any("deaf from step 0" in r.getMessage() for r in caplog.records)


def test_show_is_quiet_for_a_radio_that_reaches(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = _attrition_with_drop_prob(tmp_path, 0.1)
    with caplog.at_level(logging.WARNING):
        assert main(["scenario", "show", str(path)]) == 0
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
