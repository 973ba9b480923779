"""Checks shared by the fault tests: world truth, team knowledge, agent logs, orphans."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from sitl_bridge.swarm.report import read_world_log
from tests.harness.fault_swarm import FaultSwarm
from tests.harness.swarm_harness import alive


def decisions(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r.get("kind") == "decision"]


def summary(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    return next((r for r in reversed(records) if r.get("kind") == "summary"), None)


def log_parses_to_the_end(path: Path) -> tuple[int, bool]:
    """(complete records, whether the last line was torn); AssertionError if any line but
    the last fails to parse (a kill may tear only the record being written)."""
    lines = path.read_bytes().split(b"\n")
    tail = lines.pop()  # after the last newline: empty, or a torn record
    for i, line in enumerate(lines):
        json.loads(line)  # raises on a damaged record in the middle
        assert line.strip(), f"{path}: empty line {i}"
    return len(lines), bool(tail)


def all_targets_found(swarm: FaultSwarm) -> bool:
    """World truth: the last recorded world message has every target found."""
    messages, _ = read_world_log(swarm.out / "world.jsonl")
    return bool(messages) and bool(messages[-1].targets) and all(t.found for t in messages[-1].targets)


def targets_ever_found(swarm: FaultSwarm) -> set[int]:
    """Indices of targets some world message (of any server run) marks found."""
    messages, _ = read_world_log(swarm.out / "world.jsonl")
    return {i for m in messages for i, t in enumerate(m.targets) if t.found}


def true_targets_ned_m(swarm: FaultSwarm) -> np.ndarray:
    """(n_targets, 3) the scenario's target positions in local NED metres."""
    from sim.geo import world_to_ned_m

    mpu = swarm.scenario.space.meters_per_unit
    return np.array([world_to_ned_m(np.asarray(t.position), mpu) for t in swarm.scenario.targets])


def assert_team_knowledge_right(swarm: FaultSwarm, tolerance_m: float = 5.0) -> None:
    """Every UAV's last team message names exactly the true targets (each within
    ``tolerance_m`` of one, one report per target)."""
    truth = true_targets_ned_m(swarm)
    # the watcher (a viewer) keeps any UAV index it hears; the members are what counts here
    team = {uav: msg for uav, msg in swarm.watcher.snapshot().team.items() if uav < swarm.n}
    assert sorted(team) == list(range(swarm.n)), f"team messages from {sorted(team)}"
    for uav, msg in team.items():
        reported = np.array([t.pos_ned_m for t in msg.targets_found]).reshape(-1, 3)
        assert len(reported) == len(truth), f"uav {uav} knows {len(reported)} targets: {reported}"
        d = np.linalg.norm(reported[:, None, :] - truth[None, :, :], axis=2)
        assert sorted(d.argmin(axis=1).tolist()) == list(range(len(truth))), f"uav {uav}: {reported}"
        assert d.min(axis=1).max() <= tolerance_m, f"uav {uav}: {reported} vs {truth}"


def processes_of(swarm: FaultSwarm) -> list[psutil.Process]:
    out = []
    for child in swarm.children.children:
        try:
            out.append(psutil.Process(child.pid))
            out.extend(psutil.Process(child.pid).children(recursive=True))
        except psutil.NoSuchProcess:
            continue
    return out


def assert_no_orphans(swarm: FaultSwarm, seen: list[psutil.Process]) -> None:
    left = alive(seen) + [psutil.Process(c.pid) for c in swarm.children.children if c.poll() is None]
    assert left == [], f"left running: {left}"
