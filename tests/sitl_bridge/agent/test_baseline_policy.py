"""``--policy bayes-search`` / ``greedy-frontier`` in the agent: the simulator's baselines flown by
one UAV from its team picture, through the decision maker (sitl_bridge/agent/baseline_policy.py)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.agent.baseline_policy import (
    HeardBayesSearch,
    TeamBaselinePolicy,
    is_agent_baseline,
    make_agent_baseline,
)
from sitl_bridge.agent.config import AGENT_BASELINES
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker
from sitl_bridge.agent.sweep_policy import SWEEP_POLICY_NAMES, LaneSweepPolicy
from sitl_bridge.agent.team import HeardPeers, TeamKnowledge
from sitl_bridge.bus.messages import TeamMessage

SCENARIO = load_scenario("moving-targets")  # 40 x 40 x 6, 8 UAVs, axis6+hover, radar 3, P_d 0.9
MPU = SCENARIO.space.meters_per_unit
OWN = 1
OWN_WORLD = np.array([7.5, 1.0, 3.0])  # UAV 1's start
NORTH_PEAK = np.array([7.5, 12.0, 3.0])  # 11 units north of UAV 1
EAST_PEAK = np.array([18.5, 1.0, 3.0])  # 11 units east


def _ned(world: np.ndarray) -> np.ndarray:
    return world_to_ned_m(np.asarray(world, float), MPU)


def _inputs(step: int, peers: dict[int, np.ndarray] | None = None, swept: frozenset[int] = frozenset(),
            visits: np.ndarray | None = None, pos_world: np.ndarray = OWN_WORLD) -> DecisionInputs:
    peers = peers or {}
    heard = HeardPeers(pos_ned_m={p: _ned(w) for p, w in peers.items()},
                       vel_ned_m_s={p: np.zeros(3) for p in peers}, swept=swept)
    return DecisionInputs(pos_ned_m=_ned(pos_world), vel_ned_m_s=np.zeros(3), obstacles=[], peers=[],
                          visits=np.zeros(SCENARIO.space.grid_shape, np.int64) if visits is None else visits,
                          found_targets=0, step=step, heard=heard)


def _two_peaks(policy: TeamBaselinePolicy) -> HeardBayesSearch:
    """The map by hand: 0.55 of the mass in the fine cell at NORTH_PEAK, 0.45 at EAST_PEAK."""
    bayes = policy.controller
    assert isinstance(bayes, HeardBayesSearch)
    p = np.zeros(bayes.grid.shape)
    for peak, mass in ((NORTH_PEAK, 0.55), (EAST_PEAK, 0.45)):
        p[tuple(np.floor(peak / bayes.grid.cell).astype(int))] = mass
    bayes.belief.p[0] = p
    return bayes


def _mass_near(bayes: HeardBayesSearch, where: np.ndarray, radius: float = 2.5) -> float:
    centres = bayes.grid.centres()
    return float(bayes.belief.p[0][np.linalg.norm(centres - where, axis=-1) <= radius].sum())


def _maker(name: str = "bayes-search") -> tuple[DecisionMaker, TeamBaselinePolicy]:
    policy = make_agent_baseline(name, SCENARIO, OWN)
    assert isinstance(policy, TeamBaselinePolicy)
    return DecisionMaker(SCENARIO, policy, OWN, decision_budget_s=None), policy


def _heading(vel_ned_m_s: np.ndarray) -> str:
    north, east, down = vel_ned_m_s
    return {0: "north" if north > 0 else "south", 1: "east" if east > 0 else "west",
            2: "down" if down > 0 else "up"}[int(np.argmax(np.abs(vel_ned_m_s)))]


def test_bayes_search_flies_to_the_higher_peak_of_a_hand_made_map() -> None:
    maker, policy = _maker()
    _two_peaks(policy)
    decision = maker.decide(_inputs(step=1))  # step 1: the map is not reset to the prior
    assert decision.refusal is None
    assert _heading(decision.policy_vel_ned_m_s) == "north"
    assert np.linalg.norm(decision.policy_vel_ned_m_s) == pytest.approx(SCENARIO.speed_m_s)


def test_a_peer_at_the_higher_peak_claims_it_and_the_uav_takes_the_other() -> None:
    """Deconfliction from the team picture: peer 0 (it picks first) sits on the north peak, so
    UAV 1 values the map less what peer 0's look will take there, and goes east."""
    maker, policy = _maker()
    bayes = _two_peaks(policy)
    decision = maker.decide(_inputs(step=1, peers={0: NORTH_PEAK}))  # heard of, no sweep this step
    assert _heading(decision.policy_vel_ned_m_s) == "east"
    assert _mass_near(bayes, NORTH_PEAK) > 0.5  # the peer's position alone removes no mass


def test_a_heard_sweep_removes_mass_and_an_unheard_one_does_not() -> None:
    _, unheard = _maker()
    _, heard = _maker()
    kept, swept = _two_peaks(unheard), _two_peaks(heard)
    unheard.see_team(_inputs(step=1, peers={0: NORTH_PEAK}))
    unheard.act(np.zeros(1))
    heard.see_team(_inputs(step=1, peers={0: NORTH_PEAK}, swept=frozenset({0})))
    heard.act(np.zeros(1))
    before = 0.55  # the north peak's mass, diffused this step but not moved more than a cell
    assert _mass_near(kept, NORTH_PEAK) == pytest.approx(before, rel=1e-6)
    # Bayes with a miss at P_d 0.9: 0.55 * 0.1 / (0.55 * 0.1 + 0.45) ~ 0.109 of the mass is left there
    assert _mass_near(swept, NORTH_PEAK) == pytest.approx(0.055 / (0.055 + 0.45), abs=0.02)
    assert _mass_near(swept, NORTH_PEAK) + _mass_near(swept, EAST_PEAK) == pytest.approx(1.0, abs=1e-9)


def test_a_peer_not_heard_is_not_planned_for() -> None:
    policy = make_agent_baseline("bayes-search", SCENARIO, OWN)
    assert isinstance(policy, TeamBaselinePolicy)
    policy.see_team(_inputs(step=0, peers={2: np.array([12.5, 1.0, 3.0])}))
    active = policy.world.env.state.uav_active[0]
    assert active.tolist() == [False, True, True, False, False, False, False, False]


def test_greedy_frontier_flies_to_the_one_cell_its_team_map_has_not_visited() -> None:
    maker, _ = _maker("greedy-frontier")
    visits = np.ones(SCENARIO.space.grid_shape, np.int64)
    visits[3, 9, 1] = 0  # x in [6, 8), y in [18, 20), z in [2, 4): due north of UAV 1 at (7.5, 1, 3)
    decision = maker.decide(_inputs(step=1, visits=visits))
    assert decision.refusal is None and _heading(decision.policy_vel_ned_m_s) == "north"


def test_act_without_the_team_picture_is_refused_not_flown() -> None:
    policy = make_agent_baseline("bayes-search", SCENARIO, OWN)
    with pytest.raises(RuntimeError, match="see_team"):
        policy.act(np.zeros(1))


def test_the_names_the_agent_knows() -> None:
    assert (*SWEEP_POLICY_NAMES, "bayes-search", "greedy-frontier") == AGENT_BASELINES
    assert all(is_agent_baseline(n) for n in AGENT_BASELINES)
    assert not is_agent_baseline("large") and not is_agent_baseline(None)
    assert isinstance(make_agent_baseline("lawnmower", SCENARIO, 0), LaneSweepPolicy)
    herding = make_agent_baseline("herding-sweep", SCENARIO, 0)
    assert isinstance(herding, LaneSweepPolicy) and herding.pattern == "herding"
    assert make_agent_baseline("drift-sweep", SCENARIO, 0).pattern == "drift"
    with pytest.raises(ValueError, match="bayes-search, greedy-frontier"):
        make_agent_baseline("random", SCENARIO, 0)


def test_the_team_knowledge_says_who_was_heard_since_the_last_step() -> None:
    team = TeamKnowledge(SCENARIO, OWN, stale_after_s=1.5)
    here = tuple(_ned(NORTH_PEAK).tolist())
    team.merge(TeamMessage(0, 1, 10.0, here, (1.0, 0.0, 0.0), "searching"), heard_s=10.0)  # type: ignore[arg-type]
    first = team.take_heard(10.2)
    assert first.swept == {0} and np.allclose(first.pos_ned_m[0], here)  # as sent, not extrapolated
    assert team.take_heard(10.4).swept == frozenset() and 0 in team.take_heard(10.4).pos_ned_m
    assert team.take_heard(12.0).pos_ned_m == {}  # stale: left out


def test_the_agent_baselines_load_no_torch() -> None:
    code = ("import sys; from sitl_bridge.agent.baseline_policy import make_agent_baseline; "
            "from sim.scenario import load_scenario; make_agent_baseline('bayes-search', load_scenario('large'), 0); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


def _visits_with(*worlds: np.ndarray) -> np.ndarray:
    visits = np.zeros(SCENARIO.space.grid_shape, np.int64)
    for world in worlds:
        visits[tuple(np.floor(np.asarray(world) / SCENARIO.space.cell_size).astype(int))] = 1
    return visits


def test_team_map_cells_no_heard_sweep_explains_count_as_late_sweeps_once() -> None:
    """A full map merged after a partition (or a lost message's visits repaired): the ground the
    other side searched loses its mass, once, and cells a heard sweep explains are not counted
    twice."""
    _, merged = _maker()
    bayes = _two_peaks(merged)
    merged.see_team(_inputs(step=1, visits=_visits_with(OWN_WORLD, NORTH_PEAK)))  # nobody is at the north peak
    merged.act(np.zeros(1))
    once = _mass_near(bayes, NORTH_PEAK)
    assert once == pytest.approx(0.055 / (0.055 + 0.45), abs=0.02)  # as a heard sweep there
    merged.see_team(_inputs(step=2, visits=_visits_with(OWN_WORLD, NORTH_PEAK)))  # the same map: nothing new
    merged.act(np.zeros(1))
    assert _mass_near(bayes, NORTH_PEAK) == pytest.approx(once, rel=0.05)
    _, explained = _maker()
    swept = _two_peaks(explained)
    explained.see_team(_inputs(step=1, peers={0: NORTH_PEAK}, swept=frozenset({0}),
                               visits=_visits_with(OWN_WORLD, NORTH_PEAK)))  # its message brought the cell
    explained.act(np.zeros(1))
    assert _mass_near(swept, NORTH_PEAK) == pytest.approx(once, abs=1e-3)  # one sweep (two would leave ~0.012)
