"""``swarmsearch swarm`` with a planned UAV failure (issue 12), end to end: the small attrition
world of ``tests/scenarios/attrition-small.toml`` (3 UAVs, 1 fails early), the lawnmower flown
(or the pooled sweep) by the agents. The server fails the UAV its seeded plan picks, at its
step; the agent leaves (exit 3); the survivors take over its unswept lanes and find every target; report.json lists the
failure (the server's record) and calls the run a success; the failed vehicle never moves again
once down."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.agent.exit_codes import EXIT_VEHICLE_FAILED, VEHICLE_FAILED_OUTCOME
from sitl_bridge.autopilot.vehicle_failure import FAILURE_TEXT
from sitl_bridge.sitl.world_truth import ScenarioWorld
from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm
from sitl_bridge.swarm.tlogs import read_tlog

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(400)]
SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "attrition-small.toml"
SEED, SPEED = 0, 4.0


@pytest.mark.parametrize("policy", ["lawnmower", "pooled-sweep"])
def test_a_swarm_loses_its_planned_uav_and_the_survivors_find_every_target(tmp_path: Path, policy: str) -> None:
    scenario = load_scenario(SMALL)
    plan = ScenarioWorld(scenario, np.random.default_rng(np.random.SeedSequence(SEED).spawn(2)[0])).failure_steps()
    (lost,) = np.flatnonzero(plan >= 0).tolist()
    out = tmp_path / "run"
    report = run_swarm(SwarmConfig(scenario=str(SMALL), policy=policy, speed=SPEED, seed=SEED, out_dir=out,
                                   progress_tty=False))
    assert json.loads((out / "report.json").read_text()) == report
    (failure,) = report["uav_failures"]
    assert (failure["uav"], failure["step"]) == (lost, int(plan[lost]))
    due_s = int(plan[lost]) * scenario.space.step_s
    assert due_s - 1e-6 <= failure["time_s"] <= due_s + 0.011
    agents = {a["uav"]: a for a in report["agents"]}
    assert agents[lost]["exit_code"] == EXIT_VEHICLE_FAILED and agents[lost]["outcome"] == VEHICLE_FAILED_OUTCOME
    survivors = [u for u in range(scenario.n_uav) if u != lost]
    assert all(agents[u]["outcome"] == "complete" and agents[u]["exit_code"] == 0 for u in survivors), agents
    assert report["targets_found"] == report["targets_total"] == scenario.n_targets
    assert report["collisions"] == 0 and report["agents_failed"] == []
    assert report["success"] is True, report["run"]["stop_reason"]
    # the survivors heard of the loss, took over its lanes and planned their loops over each other
    for u in survivors:
        team = [r for r in read_events(out / f"agent{u}.jsonl") if r.get("kind") == "team"]
        assert team and team[0]["lost"] == [lost] and team[0]["members"] == survivors, team
    # the failed vehicle: one STATUSTEXT, and once on the ground it stays where it is
    tlog = read_tlog(out / "tlogs" / f"vehicle{lost + 1}.tlog", lost + 1)
    assert [t.text for t in tlog.texts].count(FAILURE_TEXT) == 1
    world = [json.loads(line) for line in (out / "world.jsonl").read_text().splitlines()]
    track = np.array([next(v["pos_ned_m"] for v in msg["vehicles"] if v["uav"] == lost) for msg in world])
    down = np.flatnonzero((track[:, 2] >= -1e-6) & (np.arange(len(track)) > np.argmin(track[:, 2])))
    assert len(down) > 10, "the failed vehicle never came down"
    assert np.array_equal(track[down[0]:], np.broadcast_to(track[down[0]], track[down[0]:].shape))
    assert np.linalg.norm(track[down[0], :2] - np.asarray(failure["pos_ned_m"][:2])) < 5.0  # it fell in place
    assert report["pictures"], "the pictures mark the failure (matplotlib is a test dependency)"
