"""The scenario's limited radio on the agent's team-message intake (sitl_bridge/agent/radio.py):
range, seeded losses and delay against hand-made cases, ``--comm-model off`` and perfect comms
passing everything, and the same rules over real zenoh sessions on loopback."""

from __future__ import annotations

import time
import uuid

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import Comm, load_scenario
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.eventlog import EventLog
from sitl_bridge.agent.radio import DROPPED, OUT_OF_RANGE, TeamIntake
from sitl_bridge.agent.runner import AgentRunner
from sitl_bridge.agent.swarm_clock import SwarmClock
from sitl_bridge.agent.sweep_policy import LaneSweepPolicy
from sitl_bridge.bus.messages import MessageLimits, TeamMessage
from sitl_bridge.bus.session import SwarmBus, zenoh_config
from sitl_bridge.links.base import VehicleTelemetry
from sitl_bridge.tracking.config import tracker_config_for
from sitl_bridge.tracking.registry import make_tracker
from tests.conftest import scenario_with
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

MPU = 10.0  # the attrition world's metres per world unit
OWN_WORLD = np.array([20.0, 20.0, 3.0])


def _ned(world: np.ndarray | list[float]) -> tuple[float, float, float]:
    return tuple(float(v) for v in world_to_ned_m(np.asarray(world, float), MPU))  # type: ignore[return-value]


def _msg(uav: int, seq: int, world: np.ndarray | list[float], stamp_s: float = 100.0) -> TeamMessage:
    return TeamMessage(uav=uav, seq=seq, stamp_s=stamp_s, pos_ned_m=_ned(world), vel_ned_m_s=(0.0, 0.0, 0.0),
                       status="searching")


def test_a_message_is_heard_only_within_range_of_the_own_position() -> None:
    intake = TeamIntake(Comm(range=15.0), MPU, own_uav=0)
    own = _ned(OWN_WORLD)
    inside = _msg(1, 0, OWN_WORLD + [9.0, 12.0, 0.0])   # 15 units: on the edge, heard
    outside = _msg(2, 0, OWN_WORLD + [9.0, 12.0, 0.5])  # 15.008 units: not heard
    above = _msg(3, 0, OWN_WORLD + [0.0, 0.0, -3.0])    # 3 units straight down: heard
    assert intake.offer(inside, 1.0, own, step=0) is None
    assert intake.offer(outside, 1.0, own, step=0) == OUT_OF_RANGE
    assert intake.offer(above, 1.0, own, step=0) is None
    assert [m.uav for m, _ in intake.deliver(0, now_s=1.0)] == [1, 3]
    assert intake.counts == {"accepted": 2, OUT_OF_RANGE: 1, "delivered": 2}


def test_losses_come_at_the_configured_rate_seeded_by_message_not_by_arrival_order() -> None:
    comm = Comm(drop_prob=0.3)
    own = _ned(OWN_WORLD)
    messages = [_msg(sender, seq, OWN_WORLD) for seq in range(700) for sender in (1, 2, 3)]

    def lost(order: list[TeamMessage], seed: int, uav: int = 0) -> set[tuple[int, int]]:
        intake = TeamIntake(comm, MPU, own_uav=uav, seed=seed)
        return {(m.uav, m.seq) for m in order if intake.offer(m, 0.0, own, step=0) == DROPPED}

    first = lost(messages, seed=7)
    assert lost(messages[::-1], seed=7) == first  # another arrival order: the same messages lost
    assert abs(len(first) / len(messages) - 0.3) < 0.04  # 2100 draws: 0.3 +- 4.0 sigma
    assert lost(messages, seed=8) != first and lost(messages, seed=7, uav=1) != first  # the seed and the UAV matter
    assert lost(messages, seed=7) == first  # and the run repeats


def test_a_delayed_message_is_handed_on_delay_steps_later_and_heard_then() -> None:
    intake = TeamIntake(Comm(delay_steps=2), MPU, own_uav=0)
    own = _ned(OWN_WORLD)
    assert intake.offer(_msg(1, 0, OWN_WORLD), 10.0, own, step=5) is None
    assert intake.deliver(5, now_s=10.0) == [] and intake.deliver(6, now_s=10.5) == []
    assert intake.offer(_msg(2, 0, OWN_WORLD), 10.9, own, step=7) is None
    (msg, heard_s), = intake.deliver(7, now_s=11.0)
    assert (msg.uav, heard_s) == (1, 11.0) and intake.in_flight() == 1
    assert [(m.uav, h) for m, h in intake.deliver(9, now_s=12.0)] == [(2, 12.0)]


@pytest.mark.parametrize(("scenario_name", "mode"), [("attrition", "off"), ("large", "scenario")])
def test_off_and_perfect_comms_pass_every_message_at_once(scenario_name: str, mode: str) -> None:
    """``off`` on a scenario with [comm], and a scenario without one: every message, in the step
    it came, heard when it came (today's behaviour)."""
    intake = TeamIntake.for_scenario(load_scenario(scenario_name), mode, own_uav=0, seed=3)
    assert intake.comm is None and intake.describe().startswith("off")
    far = [_msg(sender, seq, [0.0, 0.0, 0.0] if sender % 2 else [40.0, 40.0, 6.0]) for seq in range(50)
           for sender in (1, 2)]
    assert all(intake.offer(m, 2.0 + k, _ned(OWN_WORLD), step=4) is None for k, m in enumerate(far))
    delivered = intake.deliver(4, now_s=99.0)
    assert [(m.uav, m.seq) for m, _ in delivered] == [(m.uav, m.seq) for m in far]
    assert [h for _, h in delivered] == [2.0 + k for k in range(len(far))]  # heard when they came


def test_the_scenario_mode_reads_the_scenario_comm_table_and_says_so() -> None:
    intake = TeamIntake.for_scenario(load_scenario("attrition"), "scenario", own_uav=2, seed=5)
    assert intake.comm == Comm(range=15.0, drop_prob=0.1, delay_steps=1)
    text = intake.describe()
    assert "range 15 world units (150 m)" in text and "drop_prob 0.1" in text and "delay 1 step" in text
    assert intake.as_dict()["model"] == "scenario"
    with pytest.raises(ValueError, match="--comm-model must be one of scenario, off"):
        TeamIntake.for_scenario(load_scenario("attrition"), "radio", own_uav=0)
    with pytest.raises(ValueError, match="--comm-model"):
        AgentOptions(uav=0, comm_model="radio")


def _runner_on(bus: SwarmBus, comm: dict | None, comm_model: str = "scenario") -> AgentRunner:
    scenario = scenario_with("large", comm=comm) if comm is not None else load_scenario("large")
    return AgentRunner(scenario, LaneSweepPolicy(scenario, 0), link=None, bus=bus,  # type: ignore[arg-type]
                       tracker=make_tracker("cv", tracker_config_for(scenario)),
                       options=AgentOptions(uav=0, comm_model=comm_model), clock=SwarmClock(), events=EventLog(None))


@pytest.mark.network
@pytest.mark.parametrize("comm_model", ["scenario", "off"])
def test_the_runner_applies_range_and_delay_to_team_messages_over_real_zenoh(comm_model: str) -> None:
    """Peers 1 and 2 send from 25 and 5 world units away over real zenoh sessions; the runner's
    intake (range 15, one step late) hears only peer 2, a step after taking its message off the
    bus; with ``--comm-model off`` it hears both in the step their messages come."""
    swarm = f"test-{uuid.uuid4().hex[:12]}"
    port = free_tcp_port()
    limits = MessageLimits(max_uav=8, grid_shape=(20, 20, 3))
    own_world = np.array([10.0, 10.0, 3.0])
    where = {1: own_world + [25.0, 0.0, 0.0], 2: own_world + [3.0, 4.0, 0.0]}
    telemetry = VehicleTelemetry(position_ned_m=world_to_ned_m(own_world, MPU), velocity_ned_m_s=np.zeros(3),
                                 link_alive=True)

    def bus(uav: int, **endpoints: list[str]) -> SwarmBus:
        return SwarmBus(swarm, uav, limits=limits, config=zenoh_config(multicast_scouting=False, **endpoints))

    hub = f"tcp/127.0.0.1:{port}"
    with bus(0, listen=[hub]) as own, bus(1, connect=[hub]) as far, bus(2, connect=[hub]) as near:
        runner = _runner_on(own, {"range": 15.0, "delay_steps": 1}, comm_model)
        wait_until(lambda: own.alive_peers() == {1, 2}, what="both peers' liveliness")
        seq = iter(range(10_000))
        first_accepted: list[int] = []  # the step in which a message was first accepted
        first_seen: dict[int, int] = {}  # peer -> the step in which it first appears in the team

        def step(want: set[int]) -> bool:
            """Both peers send; one decision step's intake (the runner's _ingest_bus)."""
            k = next(seq)
            arrived = own.stats()["accepted"]["team"]
            for peer in (far, near):
                peer.publish_team(_msg(peer.uav, k, where[peer.uav], stamp_s=time.time()))
            wait_until(lambda: own.stats()["accepted"]["team"] >= arrived + 2, 30.0,
                       f"both peers' team messages of round {k} on the bus")
            accepted = runner.intake.counts["accepted"]
            runner._ingest_bus(time.time(), telemetry)
            now_step = runner.summary.steps
            if runner.intake.counts["accepted"] > accepted and not first_accepted:
                first_accepted.append(now_step)
            for p in runner.team.peers(time.time(), include_stale=True):
                first_seen.setdefault(p.uav, now_step)
            runner.summary.steps += 1
            return want <= set(first_seen)

        want = {2} if comm_model == "scenario" else {1, 2}
        wait_until(lambda: step(want), what=f"peers {sorted(want)} in the team knowledge")
        for _ in range(3):  # a few more steps: the far peer stays unheard under the scenario's radio
            step(want)
        assert set(first_seen) == want
        delay = 1 if comm_model == "scenario" else 0
        assert min(first_seen.values()) == first_accepted[0] + delay
        if comm_model == "scenario":
            assert runner.intake.counts[OUT_OF_RANGE] >= 4 and runner.intake.counts[DROPPED] == 0
            peer, = runner.team.peers(time.time(), include_stale=True)
            np.testing.assert_allclose(peer.pos_ned_m, _ned(where[2]), atol=1e-6)
        else:
            assert runner.intake.counts[OUT_OF_RANGE] == 0


def test_the_agent_log_says_which_comm_model_is_in_force_at_start(tmp_path) -> None:
    from sitl_bridge.agent.eventlog import read_events

    scenario = load_scenario("attrition")
    for mode in ("scenario", "off"):
        events = EventLog(tmp_path / f"{mode}.jsonl")
        runner = AgentRunner(scenario, LaneSweepPolicy(scenario, 0), link=None, bus=None,  # type: ignore[arg-type]
                             tracker=make_tracker("cv", tracker_config_for(scenario)),
                             options=AgentOptions(uav=0, comm_model=mode, comm_seed=2), clock=SwarmClock(),
                             events=events)
        runner._log_comm_start()
        events.close()
        record, = [r for r in read_events(tmp_path / f"{mode}.jsonl") if r["kind"] == "comm"]
        assert (record["event"], record["model"], record["seed"]) == ("start", mode, 2)
        assert record["range"] == (15.0 if mode == "scenario" else None)
