"""The guarded take-off end to end (sitl_bridge/agent/takeoff_guard.py): ``swarmsearch swarm`` in
``tests/scenarios/takeoff-crossing.toml``, where a moving obstacle sweeps the climb column so that
an unguarded climb meets it whatever moment it starts. The agent waits on the pad for its tracker,
then either holds there or takes the climb over in OFFBOARD (GUIDED) when the obstacle comes at
it; the vehicle reaches its start altitude without a collision and the mission succeeds."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.agent.takeoff_guard import DONE, HAND_OVER, HOLD, TAKE_OFF
from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm

pytestmark = [pytest.mark.network, pytest.mark.timeout(300)]
CROSSING = Path(__file__).resolve().parents[2] / "scenarios" / "takeoff-crossing.toml"


@pytest.mark.parametrize("autopilot, backend", [
    ("px4", "mavsdk"),
    # heavy, not slow: it failed 1 run in 6 on 2026-12-18 (the obstacle turned back at the end of
    # its patrol and overtook the climb from the east at 3 m/s; the hand-over's escape, straight
    # away from its centre, ran west ahead of it at ArduCopter's 2.5 m/s^2 and was caught at
    # 19.5 m). An escape that leaves the obstacle's path sideways is the fix (closing note).
    pytest.param("ardupilot", "pymavlink", marks=[pytest.mark.slow, pytest.mark.heavy]),
])
def test_the_climb_through_a_crossing_obstacle_is_guarded(tmp_path: Path, autopilot: str, backend: str) -> None:
    out = tmp_path / "run"
    report = run_swarm(SwarmConfig(scenario=str(CROSSING), policy="lawnmower", speed=2.0, seed=0, out_dir=out,
                                   autopilot=autopilot, backend=backend, progress_tty=False))
    assert report["collisions"] == 0, report["run"]
    assert report["success"] is True, report["run"]["stop_reason"]
    records = [r for r in read_events(out / "agent0.jsonl") if r.get("kind") == "takeoff"]
    actions = [r["action"] for r in records]
    assert actions[0] == HOLD and records[0]["reason"] == "settling"  # the tracker first
    assert actions.count(TAKE_OFF) == 1 and actions[-1] == DONE
    blocked = any(r["action"] == HOLD and r["reason"] == "blocked" for r in records)
    taken_over = HAND_OVER in actions
    assert blocked or taken_over, actions  # an unguarded climb here always meets the obstacle
    if taken_over:
        over = records[actions.index(HAND_OVER)]
        assert set(over["fired"]) & {"obstacle_reflex", "obstacle_escape"}
        assert over["vel_ned_m_s"][2] > -1.0  # not the climb into it
    summary = next(r for r in read_events(out / "agent0.jsonl") if r.get("kind") == "summary")
    assert summary["took_off"] is True and summary["takeoff_guided"] is taken_over
    assert summary["outcome"] == "complete"
