"""Replay of a finished run: the recording read from a run folder, what the page gets, and the
command's answer to a folder without one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl_bridge.bus.messages import TargetTruth, VehicleTruth, WorldMessage, encode
from sitl_bridge.cli import main
from sitl_bridge.web.replay import load_recording, replay_greeting
from sitl_bridge.web.scenario_box import scenario_box_m


def _run_dir(tmp_path: Path, *, report: bool = True) -> Path:
    worlds = [WorldMessage(stamp_s=100.0 + k, vehicles=(VehicleTruth(0, (float(k), 0.0, -20.0), (1.0, 0.0, 0.0)),),
                           targets=(TargetTruth((130.0, 20.0, -15.0), k >= 2),)) for k in range(3)]
    lines = [encode(w).decode() for w in worlds]
    lines.insert(2, '{"schema": "swarmsearch.world/1", "stamp_s": 1')  # a torn line
    (tmp_path / "world.jsonl").write_text("\n".join(lines) + "\n")
    if report:
        (tmp_path / "report.json").write_text(json.dumps(
            {"scenario": "paper", "run": {"swarm_id": "swarm-abc", "clock_epoch_unix_s": 99.0}}))
    return tmp_path


def test_recording_holds_every_valid_world_in_order_and_counts_the_torn_line(tmp_path: Path) -> None:
    rec = load_recording(_run_dir(tmp_path))
    assert [w["stamp_s"] for w in rec.worlds] == [100.0, 101.0, 102.0]
    assert rec.refused == 1 and rec.swarm_id == "swarm-abc" and rec.scenario == "paper"
    assert rec.worlds[2]["targets"][0]["found"] is True
    hello, recording = replay_greeting(rec, speed=4.0)
    assert hello["type"] == "hello" and hello["mode"] == "replay" and hello["speed"] == 4.0
    assert hello["box_m"] == list(scenario_box_m("paper")) and hello["clock_origin_s"] == 99.0
    assert recording == {"type": "recording", "worlds": rec.worlds, "refused": 1}


def test_without_a_report_the_folder_names_the_run_and_the_world_spans_the_box(tmp_path: Path) -> None:
    run = tmp_path / "my-run"
    run.mkdir()
    rec = load_recording(_run_dir(run, report=False))
    assert rec.swarm_id == "my-run" and rec.scenario is None
    hello, _ = replay_greeting(rec, speed=1.0)
    assert hello["box_m"] is None and hello["world_key"] == "swarmsearch/my-run/world"


def test_a_folder_without_a_recording_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(FileNotFoundError, match="no recorded world truth"):
        load_recording(tmp_path)
    (tmp_path / "world.jsonl").write_text("not json\n")
    with pytest.raises(ValueError, match="no valid world message"):
        load_recording(tmp_path)
    assert main(["replay", str(tmp_path / "nothing-here"), "--port", "0"]) == 2
    out, err = capsys.readouterr()
    assert "swarmsearch replay: error:" in err and "no recorded world truth" in err
    assert "watch in a browser" not in out


@pytest.mark.timeout(120)
def test_sigterm_stops_the_replay_page_cleanly(tmp_path: Path) -> None:
    """``kill`` (SIGTERM) ends a page command as Ctrl-C does: the page closes and it exits 0."""
    import signal
    import subprocess
    import sys

    from tests.harness.waiting import wait_until

    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "replay", str(_run_dir(tmp_path)), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(2)]  # the torn line's warning, then the address
        assert "watch in a browser: http://" in lines[-1], lines  # printed once the page is up
        proc.send_signal(signal.SIGTERM)
        wait_until(lambda: proc.poll() is not None, timeout_s=30.0, what="the replay command to exit")
        assert proc.returncode == 0, proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
