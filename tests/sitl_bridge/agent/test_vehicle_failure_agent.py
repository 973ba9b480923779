"""The agent's side of a planned vehicle failure (issue 12): the lost peers it counts, the deployed
lawnmower planning its lanes again exactly as the baseline does, and a real agent whose vehicle
fails telling the team ("failsafe"), leaving the bus and exiting 3."""

from __future__ import annotations

import subprocess
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from policy.baselines.lawnmower import Lawnmower
from sim.env import SearchEnv
from sim.scenario import load_scenario
from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.agent.exit_codes import EXIT_VEHICLE_FAILED, VEHICLE_FAILED_OUTCOME
from sitl_bridge.agent.swarm_clock import SwarmClock
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy, TeamAwarePolicy
from sitl_bridge.agent.team_losses import FAILED_STATUS, TeamLosses
from sitl_bridge.bus.session import SwarmBus, zenoh_config
from sitl_bridge.bus.wire import DEFAULT_LIMITS, MessageLimits
from sitl_bridge.sitl.world_truth import ScenarioWorld
from sitl_bridge.swarm.argv import ZenohArgs, agent_argv, sitl_argv
from sitl_bridge.swarm.processes import python_module_argv
from tests.harness.ports import free_tcp_port, free_udp_block
from tests.harness.waiting import wait_until

REPO = Path(__file__).resolve().parents[3]
SMALL = REPO / "tests" / "scenarios" / "attrition-small.toml"


def test_a_peer_is_lost_for_good_by_its_failsafe_status_or_its_liveliness_going() -> None:
    losses = TeamLosses(4, own_uav=0)
    assert losses.members().tolist() == [True] * 4
    assert not losses.note_status(1, "searching") and not losses.note_liveliness(1, True)
    assert losses.note_status(2, FAILED_STATUS) and not losses.note_status(2, FAILED_STATUS)  # once
    assert losses.note_liveliness(3, False)
    assert not losses.note_liveliness(3, True)  # a token back (a restarted agent) does not undo it
    assert not losses.note_liveliness(0, False) and not losses.note_status(7, FAILED_STATUS)  # self, no such UAV
    assert losses.lost == {2, 3} and losses.members().tolist() == [True, True, False, False]
    with pytest.raises(ValueError):
        TeamLosses(3, own_uav=3)


def test_the_deployed_lawnmower_hands_the_lost_lanes_over_exactly_as_the_baseline() -> None:
    scenario = load_scenario(SMALL)
    env = SearchEnv(scenario, n_envs=1, seed=0, autoreset=False, backend="numpy")
    obs = env.reset()
    baseline = Lawnmower()
    failing = int(np.flatnonzero(env.state.uav_failure_step[0] >= 0)[0])
    for _ in range(int(env.state.uav_failure_step[0, failing]) + 1):
        obs, *_ = env.step(baseline.act(env, obs))
    assert env.state.uav_failed[0, failing]
    positions, step = env.state.uav_pos[0].copy(), int(env.state.step[0])  # what the baseline plans from
    baseline.act(env, obs)
    members = ~env.state.uav_failed[0]
    helped = 0
    for uav in np.flatnonzero(members):
        agent = LaneSweepPolicy(scenario, int(uav))
        assert isinstance(agent, TeamAwarePolicy)
        before = agent.waypoints.copy()
        agent.plan_over(members, positions, step)
        count = int(baseline.count[0, uav])
        assert np.array_equal(agent.waypoints, baseline.waypoints[0, uav, :count])
        assert agent.wrap_to == int(baseline.wrap_to[0, uav]) and agent.index == 0
        helped += len(agent.waypoints) > len(before)  # its first sweep, then a share of the lost lanes
    assert helped >= 1
    with pytest.raises(ValueError, match="not a member"):
        LaneSweepPolicy(scenario, failing).plan_over(members, positions, step)


@pytest.mark.network
@pytest.mark.slow  # an agent and a server as processes: about 30 s, more on a loaded machine
@pytest.mark.timeout(240)
def test_an_agent_whose_vehicle_fails_tells_the_team_leaves_the_bus_and_exits_3(tmp_path: Path) -> None:
    seed, speed = 0, 4.0
    scenario = load_scenario(SMALL)
    steps = ScenarioWorld(scenario, np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])).failure_steps()
    (uav,) = np.flatnonzero(steps >= 0).tolist()
    peer = (uav + 1) % scenario.n_uav
    sid, base, zport = f"test-{uuid.uuid4().hex[:12]}", free_udp_block(scenario.n_uav, "127.0.0.1"), free_tcp_port()
    port = base + uav
    epoch = time.time()
    server = subprocess.Popen(python_module_argv(sitl_argv(
        scenario=str(SMALL), speed=speed, seed=seed, base_port=base, bind_host="127.0.0.1", bind_base_port=0,
        gcs_bind_base_port=0, clock_epoch=epoch, duration=120.0)), cwd=REPO, stdout=subprocess.DEVNULL,
        stderr=open(tmp_path / "sitl.err", "wb"))  # noqa: SIM115 - closed with the process
    log = tmp_path / "agent.jsonl"
    agent = subprocess.Popen(python_module_argv(agent_argv(
        uav=uav, scenario=str(SMALL), policy="lawnmower", connect=f"udpin://127.0.0.1:{port}", backend="pymavlink",
        swarm_id=sid, speed=speed, clock_epoch=epoch, log=log,
        zenoh=ZenohArgs(listen=(f"tcp/127.0.0.1:{zport}",), multicast_scouting=False))), cwd=REPO,
        stdout=subprocess.DEVNULL, stderr=open(tmp_path / "agent.err", "wb"))  # noqa: SIM115
    try:
        conf = zenoh_config(connect=[f"tcp/127.0.0.1:{zport}"], multicast_scouting=False)
        heard: list = []
        events: list = []
        limits = MessageLimits(max_uav=scenario.n_uav, grid_shape=scenario.space.grid_shape,
                               max_age_s=DEFAULT_LIMITS.max_age_s * speed,
                               max_future_s=DEFAULT_LIMITS.max_future_s * speed)
        clock = SwarmClock(speed=speed, epoch_unix_s=epoch)  # the agent's stamps are on the swarm clock
        with SwarmBus(sid, peer, config=conf, clock=clock.now, limits=limits) as bus:
            wait_until(lambda: uav in bus.alive_peers(), 60, "the agent's liveliness token")
            code = wait_until(lambda: (heard.extend(m for m, _ in bus.poll_team()),
                                       events.extend(bus.poll_peer_events()), agent.poll())[-1] is not None,
                              120, lambda: f"the agent to exit ({(tmp_path / 'agent.err').read_text()[-1500:]})")
            wait_until(lambda: (events.extend(bus.poll_peer_events()), uav not in bus.alive_peers())[-1], 30,
                       "the agent's token to go")
            heard.extend(m for m, _ in bus.poll_team())
        assert code and agent.returncode == EXIT_VEHICLE_FAILED, (tmp_path / "agent.err").read_text()[-3000:]
        statuses = [m.status for m in heard if m.uav == uav]
        assert statuses and statuses[-1] == FAILED_STATUS and statuses.count(FAILED_STATUS) == 1, statuses
        assert any(e.uav == uav and not e.alive for e in events)
        records = read_events(log)
        summary = records[-1]
        assert summary["kind"] == "summary" and summary["outcome"] == VEHICLE_FAILED_OUTCOME
        assert any(r.get("kind") == "link" and "vehicle failed" in r.get("event", "") for r in records)
        assert "VEHICLE FAILED" in (tmp_path / "agent.err").read_text()
    finally:
        for proc in (agent, server):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=10)
