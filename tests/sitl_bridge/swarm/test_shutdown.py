"""``swarmsearch swarm`` stops cleanly: an agent killed with SIGKILL mid-run is reported while
the others fly on, and a SIGTERM to the launcher stops everything; in both cases no process
it started is left behind (checked with psutil on every pid seen under the launcher)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import psutil
import pytest

from tests.harness.swarm_harness import (
    alive,
    decisions_logged,
    descendants,
    kill_tree,
    paper_policy,
    start,
    swarm_cli,
    wait_recording_descendants,
)
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.timeout(300)]


def _agent_process(launcher_pid: int, uav: int) -> psutil.Process | None:
    for p in descendants(launcher_pid):
        try:
            cmd = p.cmdline()
        except psutil.NoSuchProcess:
            continue
        if "agent" in cmd and "--uav" in cmd and cmd[cmd.index("--uav") + 1] == str(uav):
            return p
    return None


def _fly_until(tmp_path: Path, policy: str, action) -> tuple[int, dict, list[psutil.Process]]:  # type: ignore[no-untyped-def]
    """Start a paper swarm, wait until agent 1 decides, run ``action(launcher_pid)``, then
    wait for the launcher to end; returns (exit code, report, every child pid seen)."""
    out = tmp_path / "run"
    proc = start(swarm_cli("swarm", "--scenario", "paper", "--policy", policy, "--speed", "4", "--out", str(out)),
                 tmp_path / "launcher.out")
    seen: dict[int, psutil.Process] = {}
    try:
        wait_until(lambda: decisions_logged(out / "agent1.jsonl") >= 5
                 and all(decisions_logged(out / f"agent{i}.jsonl") >= 2 for i in range(4)), 90,
                 "every agent's first decisions")
        for p in descendants(proc.pid):
            seen.setdefault(p.pid, p)
        action(proc.pid)
        rc = wait_recording_descendants(proc, 150, seen)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    return rc, json.loads((out / "report.json").read_text()), list(seen.values())


def test_a_killed_agent_is_reported_the_rest_finish_and_nothing_is_left(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)

    def kill_agent_1(launcher_pid: int) -> None:
        victim = _agent_process(launcher_pid, 1)
        assert victim is not None
        victim.send_signal(signal.SIGKILL)

    rc, report, children = _fly_until(tmp_path, policy, kill_agent_1)
    assert rc == 1
    assert report["success"] is False
    assert report["agents_failed"] == [1]
    killed = report["agents"][1]
    assert killed["exit"] == "killed by SIGKILL" and killed["outcome"] == "no summary (process died)"
    for agent in (report["agents"][i] for i in (0, 2, 3)):
        # the others were not stopped by the launcher: they ended on their own with a summary
        assert agent["stopped_by_launcher"] is False, agent
        assert agent["outcome"] in ("complete", "time limit"), agent
    assert report["run"]["stop_reason"] == "all agents finished"
    # the orphaned vehicle stopped getting setpoints: the simulator's offboard-loss failsafe fired
    assert any(e["uav"] == 1 and e["text"].startswith("Failsafe") for e in report["failsafe_events"])
    assert len(children) >= 5 and alive(children) == []


def test_sigterm_to_the_launcher_stops_every_process_and_still_reports(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    rc, report, children = _fly_until(tmp_path, policy, lambda pid: psutil.Process(pid).send_signal(signal.SIGTERM))
    assert rc == 1
    assert report["run"]["stop_reason"] == "interrupted (SIGTERM)"
    assert report["success"] is False
    for agent in report["agents"]:
        # each agent got SIGINT from the launcher, held its vehicle and wrote its summary
        assert agent["stopped_by_launcher"] is True and agent["outcome"] == "interrupted", agent
    assert report["server"] is not None  # the server wrote its statistics on the way out
    assert len(children) >= 5 and alive(children) == []
