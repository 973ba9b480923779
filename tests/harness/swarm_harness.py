"""Helpers for the swarm launcher tests: a policy to fly, child-process bookkeeping, waits."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import psutil

from policy.runtime.artifact import ArtifactError, resolve_policy_path

REPO = Path(__file__).resolve().parents[2]


def paper_policy(cache_dir: Path) -> str:
    """The shipped ``paper`` policy, or (until it is shipped) one trained here for 25 s and
    cached in ``cache_dir`` (the paper scenario's PPO reaches 100% greedy success in that)."""
    try:
        return str(resolve_policy_path("paper"))
    except ArtifactError:
        pass
    out = cache_dir / "paper-policy"
    policy = out / "policy.npz"
    if not policy.exists():
        subprocess.run([sys.executable, "-m", "sitl_bridge", "train", "--scenario", "paper", "--seed", "0",
                        "--out", str(out), "--max-seconds", "25", "--threads", "1", "--no-progress"],
                       check=True, cwd=REPO, capture_output=True, timeout=240)
    return str(policy)


def swarm_cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "sitl_bridge", *args]


def start(argv: list[str], log_path: Path) -> subprocess.Popen:
    """Start a CLI in its own session, stdout to ``log_path`` (stderr beside it as .err)."""
    return subprocess.Popen(argv, cwd=REPO, stdout=open(log_path, "wb"),
                            stderr=open(log_path.with_suffix(".err"), "wb"),
                            start_new_session=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def alive(procs: list[psutil.Process]) -> list[psutil.Process]:
    """Those still running (zombies count as gone: they hold no resources and no CPU)."""
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            continue
    return out


def wait_recording_descendants(proc: subprocess.Popen, timeout_s: float,
                               seen: dict[int, psutil.Process]) -> int:
    """Wait for ``proc`` to exit (at most ``timeout_s``), adding every descendant seen on the
    way to ``seen`` (pid -> process) so a test can check afterwards that none outlived it."""
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        for p in descendants(proc.pid):
            seen.setdefault(p.pid, p)
        time.sleep(0.2)
    return proc.wait(10)


def kill_tree(proc: subprocess.Popen) -> None:
    """Last-resort clean-up of a test's launcher and everything under it."""
    for p in [*descendants(proc.pid)]:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    if proc.poll() is None:
        proc.kill()
        proc.wait(10)


def decisions_logged(path: Path) -> int:
    if not path.exists():
        return 0
    count = 0
    for line in path.read_text().splitlines():
        try:
            count += json.loads(line).get("kind") == "decision"
        except json.JSONDecodeError:
            continue
    return count


def run_paper_swarm(out: Path, *args: str, timeout_s: float = 240) -> tuple[int, dict]:
    """``swarmsearch swarm --scenario paper --speed 4`` with ``args`` into ``out``: (exit code, report)."""
    done = subprocess.run(swarm_cli("swarm", "--scenario", "paper", "--speed", "4", "--no-plots", "--out", str(out),
                                    *args), cwd=REPO, capture_output=True, text=True, timeout=timeout_s, check=False)
    report_path = out / "report.json"
    assert report_path.exists(), f"no report (exit {done.returncode}):\n{done.stderr[-3000:]}"
    return done.returncode, json.loads(report_path.read_text())


def agent_summary(out: Path, uav: int) -> dict:
    """The ``summary`` record of UAV ``uav``'s event log in the swarm run folder ``out``."""
    from sitl_bridge.agent.eventlog import read_events

    return next(r for r in read_events(out / f"agent{uav}.jsonl") if r["kind"] == "summary")

