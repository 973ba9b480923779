"""The agent's decision step on the policy contract: it carries the policy's state from one
decision to the next, a fresh maker (a restarted agent) starts from zeros, and the run-time
guard turns an exception, NaN, a bad action or an act slower than the decision period into a
hold (a zero velocity), a counted refusal and a logged ``policy`` event."""

from __future__ import annotations

import numpy as np
import pytest

from policy.runtime.loading import load_deployable_policy
from sim.scenario import load_scenario
from sitl_bridge.agent.config import AgentOptions
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.eventlog import EventLog, read_events
from sitl_bridge.agent.runner import AgentRunner
from sitl_bridge.agent.swarm_clock import SwarmClock
from sitl_bridge.tracking.config import tracker_config_for
from sitl_bridge.tracking.registry import make_tracker

PAPER = load_scenario("paper")
HARNESS = "python:tests.harness.python_policies"


def _inputs() -> DecisionInputs:
    return DecisionInputs(pos_ned_m=np.array([50.0, 50.0, -20.0]), vel_ned_m_s=np.zeros(3),
                          obstacles=[], peers=[], visits=np.zeros(PAPER.space.grid_shape, np.int32),
                          found_targets=0, step=0)


def _maker(factory: str, budget_s: float | None = None) -> DecisionMaker:
    return DecisionMaker(PAPER, load_deployable_policy(f"{HARNESS}:{factory}", PAPER), 0, decision_budget_s=budget_s)


def test_the_state_is_carried_between_decisions_and_a_new_maker_starts_from_zeros() -> None:
    maker = _maker("make_counting")
    for _ in range(4):
        decision = maker.decide(_inputs())
        assert decision.refusal is None
    assert maker.state.tolist() == [4.0]
    assert np.linalg.norm(decision.safe_vel_ned_m_s) > 0  # action 0 of paper5 is a move
    assert _maker("make_counting").state.tolist() == [0.0], "a restarted agent starts from zeros"


@pytest.mark.parametrize(("factory", "budget_s", "why"), [
    ("make_raising_act", None, "act raised RuntimeError: policy exploded"),
    ("make_bad_action", None, "expected an integer in [0, 5)"),
    ("make_nan_state", None, "NaN"),
    ("make_slow", 0.01, "longer than the decision period (10 ms)"),
])
def test_a_failed_decision_is_refused_with_a_hold_and_the_state_kept(factory, budget_s, why) -> None:
    maker = _maker(factory, budget_s)
    maker.state = np.array([7.0], np.float32)
    decision = maker.decide(_inputs())
    assert decision.refusal is not None and why in decision.refusal
    assert int(decision.action) == -1 and maker.refusals == 1
    np.testing.assert_array_equal(decision.safe_vel_ned_m_s, np.zeros(3))
    np.testing.assert_array_equal(decision.policy_vel_ned_m_s, np.zeros(3))
    assert maker.state.tolist() == [7.0]


def test_a_slow_policy_within_its_budget_is_flown() -> None:
    assert _maker("make_slow", budget_s=1.0).decide(_inputs()).refusal is None


def test_the_runner_logs_the_policy_start_and_each_refusal(tmp_path) -> None:
    path = tmp_path / "agent.jsonl"
    events = EventLog(path)
    runner = AgentRunner(PAPER, load_deployable_policy(f"{HARNESS}:make_counting", PAPER), link=None,  # type: ignore[arg-type]
                         bus=None, tracker=make_tracker("cv", tracker_config_for(PAPER)),  # type: ignore[arg-type]
                         options=AgentOptions(uav=1, greedy=False), clock=SwarmClock(speed=4.0), events=events)
    assert runner.maker.decision_budget_s == pytest.approx(PAPER.space.step_s / 4.0)
    runner._log_policy_start()
    runner._log_refusal(1.0, "act raised RuntimeError: boom")
    events.close()
    records = [r for r in read_events(path) if r["kind"] == "policy"]
    assert records[0]["event"] == "start" and records[0]["state"] == "zeros" and records[0]["state_dim"] == 1
    assert records[0]["mode"] == "sampled" and records[0]["source"] == "python"
    assert records[1]["event"] == "refused" and "boom" in records[1]["reason"]
    assert runner.summary.policy_refusals == 1 and runner.summary.as_dict()["policy_refusals"] == 1
