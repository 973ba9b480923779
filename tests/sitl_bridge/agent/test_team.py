"""Team knowledge: visit grid in the scenario's cells, target union, peers and staleness."""

from __future__ import annotations

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sim.world import cell_index
from sitl_bridge.agent.team import TeamKnowledge
from sitl_bridge.bus.messages import TargetReport, TeamMessage, decode_team, encode

PAPER = load_scenario("paper")
MPU = PAPER.space.meters_per_unit


def ned(world) -> tuple[float, float, float]:
    return tuple(float(v) for v in world_to_ned_m(np.asarray(world, float), MPU))


def peer_msg(uav=1, seq=0, stamp=10.0, pos=(0.0, 0.0, -20.0), vel=(1.0, 0.0, 0.0), targets=(), explored=(),
             status="searching", done=False) -> TeamMessage:
    return TeamMessage(uav=uav, seq=seq, stamp_s=stamp, pos_ned_m=pos, vel_ned_m_s=vel, status=status,
                       mission_complete=done, targets_found=tuple(TargetReport(p) for p in targets),
                       explored=explored)


def test_own_visits_use_the_simulators_cells_and_are_published_once():
    team = TeamKnowledge(PAPER, own_uav=0)
    assert team.visits.shape == PAPER.space.grid_shape == (14, 14, 3)
    world = np.array([4.5, 1.2, 2.0])
    cell = team.record_own_position(ned(world))
    assert cell == tuple(int(v) for v in cell_index(world, PAPER.space.cell_size, PAPER.space.grid_shape))
    assert cell == (4, 1, 2)
    team.record_own_position(ned(world))
    team.record_own_position(ned([4.5, 2.2, 2.0]))
    assert team.visits[4, 1, 2] == 2 and team.visits[4, 2, 2] == 1
    assert team.take_new_cells() == ((4, 1, 2, 2), (4, 2, 2, 1))
    assert team.take_new_cells() == ()
    assert team.visits.sum() == 3
    assert team.record_own_position(ned([20.0, -3.0, 3.0])) == (13, 0, 2)  # clipped as in sim
    with pytest.raises(ValueError):
        team.visits[0, 0, 0] = 5


def test_peer_cells_add_to_the_shared_grid():
    team = TeamKnowledge(PAPER, own_uav=0)
    team.record_own_position(ned([1.5, 1.5, 1.5]))
    result = team.merge(peer_msg(explored=((1, 1, 1, 2), (5, 6, 0, 1))), heard_s=10.0)
    assert result.accepted and result.cells == 2
    assert team.visits[1, 1, 1] == 3 and team.visits[5, 6, 0] == 1
    assert team.take_new_cells() == ((1, 1, 1, 1),)  # peers' visits are not re-published


def test_found_targets_union_deduplicated_by_distance_and_id():
    team = TeamKnowledge(PAPER, own_uav=0)
    t1, t2 = ned([2.0, 13.0, 1.5]), ned([7.0, 13.0, 2.0])
    assert team.add_found_target(t1, 1.0)
    assert not team.add_found_target(np.add(t1, [0.6, -0.4, 0.3]), 2.0)  # same target, noisy
    team.merge(peer_msg(targets=(np.add(t1, 1.0), t2)), heard_s=10.0)
    assert len(team.found_targets) == 2 and team.found_targets[1].found_by == 1
    assert not team.all_found() and team.all_found(2)
    assert team.add_found_target((500.0, 500.0, -10.0), 3.0, target_id="a")
    assert not team.add_found_target((900.0, 900.0, -10.0), 4.0, target_id="a")  # same id, moved
    assert team.add_found_target((500.5, 500.0, -10.0), 5.0, target_id="b")  # other id, close by
    assert team.all_found()
    assert len(team.target_reports()) == 4


def test_duplicates_and_reordered_messages_count_once():
    team = TeamKnowledge(PAPER, own_uav=0)
    first = peer_msg(seq=5, stamp=10.0, explored=((1, 1, 1, 1),))
    assert team.merge(first, 10.0).accepted
    assert team.merge(first, 10.1).reason == "duplicate"
    assert team.merge(peer_msg(seq=4, stamp=9.5, explored=((1, 1, 1, 1),)), 10.2).reason == "out_of_order"
    assert team.visits[1, 1, 1] == 1
    restarted = peer_msg(seq=0, stamp=20.0, explored=((1, 1, 1, 1),))
    assert team.merge(restarted, 20.0).accepted  # lower seq but later: the peer restarted
    assert team.visits[1, 1, 1] == 2
    assert team.merge(peer_msg(uav=0), 20.0).reason == "own"


def test_peers_go_stale_by_silence_or_lost_liveliness():
    team = TeamKnowledge(PAPER, own_uav=0, stale_after_s=1.5)
    team.merge(peer_msg(uav=1, stamp=10.0, pos=(10.0, 0.0, -20.0), vel=(2.0, 0.0, 0.0)), heard_s=10.0)
    team.merge(peer_msg(uav=2, stamp=10.0), heard_s=10.0)
    (p1, p2) = team.peers(now_s=10.5)
    np.testing.assert_allclose(p1.pos_ned_m, [11.0, 0.0, -20.0])  # extrapolated 0.5 s
    assert not p1.stale and p2.alive
    team.peer_alive(2, False)
    assert [p.uav for p in team.peers(10.5)] == [1]
    assert team.stale_peers(10.5) == [2]
    assert team.stale_peers(11.6) == [1, 2]  # 1 silent for 1.6 s
    assert team.peers(11.6) == []
    team.peer_alive(2, True)
    team.merge(peer_msg(uav=2, seq=1, stamp=12.0), heard_s=12.0)
    assert [p.uav for p in team.peers(12.1)] == [2]
    stale = team.peers(11.6, include_stale=True)[0]
    np.testing.assert_allclose(stale.pos_ned_m, [13.0, 0.0, -20.0])  # extrapolation capped at 1.5 s


def test_mission_complete_flags_and_own_message():
    team = TeamKnowledge(PAPER, own_uav=3)
    team.merge(peer_msg(uav=1, done=True, status="done"), heard_s=10.0)
    assert team.peers_done(10.0) == [1]
    for world in ([2.0, 13.0, 1.5], [7.0, 13.0, 2.0], [12.0, 13.0, 1.5]):
        team.add_found_target(ned(world), 11.0)
    team.record_own_position(ned([11.5, 12.5, 2.0]))
    msg = team.team_message(seq=7, stamp_s=11.0, pos_ned_m=np.array(ned([11.5, 12.5, 2.0])),
                            vel_ned_m_s=np.zeros(3), status="done")
    assert msg.mission_complete and len(msg.targets_found) == 3 and msg.explored == ((11, 12, 2, 1),)
    assert decode_team(encode(msg)) == msg  # what the team builds is valid on the wire
    other = TeamKnowledge(PAPER, own_uav=0)
    assert other.merge(msg, 11.1).new_targets == 3 and other.all_found()
    assert other.visits[11, 12, 2] == 1


def test_bad_settings_refused():
    with pytest.raises(ValueError, match="stale_after_s"):
        TeamKnowledge(PAPER, own_uav=0, stale_after_s=0.0)
