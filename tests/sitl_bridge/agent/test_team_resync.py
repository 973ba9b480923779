"""Team map resynchronisation: full maps after a peer is heard anew and now and then, merged
into the team map; found targets reported once across a partition."""

from __future__ import annotations

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.agent.team import TeamKnowledge
from sitl_bridge.bus.messages import MessageLimits, TargetReport, TeamMessage, VisitMap, decode_team, encode

PAPER = load_scenario("paper")
MPU = PAPER.space.meters_per_unit
LIMITS = MessageLimits(max_uav=PAPER.n_uav, grid_shape=PAPER.space.grid_shape)


def ned(world) -> np.ndarray:
    return world_to_ned_m(np.asarray(world, float), MPU)


class Member:
    """One agent's team knowledge and its own message counter, as the runner drives them."""

    def __init__(self, uav: int, digest: int = 0) -> None:
        self.team = TeamKnowledge(PAPER, own_uav=uav, map_digest_steps=digest)
        self.seq = 0

    def fly(self, world) -> None:
        self.team.record_own_position(ned(world))

    def message(self, now_s: float) -> TeamMessage:
        msg = self.team.team_message(self.seq, now_s, np.zeros(3), np.zeros(3), "searching")
        self.seq += 1
        return decode_team(encode(msg), limits=LIMITS)  # what travels is what the receiver decodes

    def explored(self) -> set[tuple[int, ...]]:
        return {tuple(int(v) for v in c) for c in np.argwhere(self.team.visits > 0)}


def exchange(members: list[Member], now_s: float) -> dict[int, TeamMessage]:
    """One step: every member publishes, every other one merges it."""
    sent = {m.team.own_uav: m.message(now_s) for m in members}
    for m in members:
        for uav, msg in sent.items():
            if uav != m.team.own_uav:
                m.team.merge(msg, heard_s=now_s)
    return sent


def test_a_cut_peer_and_the_others_exchange_full_maps_when_it_is_heard_again() -> None:
    hub, cut = [Member(0), Member(1)], Member(2)
    everyone = [*hub, cut]
    exchange(everyone, 10.0)  # all heard once: first messages
    exchange(everyone, 10.5)
    assert all(msg.explored_map is None for msg in exchange(everyone, 11.0).values())  # nothing due
    for m in hub:  # the partition: hub loses the cut peer's liveliness, and the other way round
        m.team.peer_alive(2, False)
    t = 11.5
    for k in range(12):  # 6 s of searching on both sides, each side hearing only itself
        hub[0].fly([1.5 + k, 1.5, 1.5])
        hub[1].fly([1.5 + k, 5.5, 1.5])
        cut.fly([12.5, 1.5 + k, 2.5])
        exchange(hub, t)
        cut.message(t)  # published into the void
        t += 0.5
    cut_cells = cut.explored()
    assert not cut_cells <= hub[0].explored()  # the cut side's cells are missing from the hub's map
    for m in hub:  # the link is back: liveliness first, then messages
        m.team.peer_alive(2, True)
    sent = exchange(everyone, t)
    assert sent[0].explored_map is not None and sent[1].explored_map is not None
    assert hub[0].team.last_map_reason == "peer_back" and hub[0].team.maps_sent["peer_back"] == 1
    sent = exchange(everyone, t + 0.5)  # the cut peer heard the others after 6 s of silence
    assert sent[2].explored_map is not None and cut.team.maps_sent["peer_back"] == 1
    union = hub[0].explored() | hub[1].explored() | cut.explored()
    assert all(m.explored() == union for m in everyone)
    assert hub[0].team.map_cells_learned == len(cut_cells)  # the hub side knew none of them
    assert all(msg.explored_map is None for msg in exchange(everyone, t + 1.0).values())  # once, not every time


def test_a_map_marks_unknown_cells_visited_once_and_repeats_change_nothing() -> None:
    team = TeamKnowledge(PAPER, own_uav=0)
    team.record_own_position(ned([1.5, 1.5, 1.5]))
    team.record_own_position(ned([1.5, 1.5, 1.5]))
    peer_grid = np.zeros(PAPER.space.grid_shape, int)
    peer_grid[1, 1, 1] = 5
    peer_grid[7, 8, 0] = 3
    msg = TeamMessage(uav=1, seq=0, stamp_s=1.0, pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                      status="searching", explored_map=VisitMap.from_explored(peer_grid))
    result = team.merge(msg, heard_s=1.0)
    assert result.accepted and result.had_map and result.map_cells == 1
    assert team.visits[1, 1, 1] == 2 and team.visits[7, 8, 0] == 1  # counts do not travel in a map
    again = TeamMessage(**{**msg.__dict__, "seq": 1, "stamp_s": 1.5})
    assert team.merge(again, heard_s=1.5).map_cells == 0 and team.visits.sum() == 3
    assert team.take_new_cells() == ((1, 1, 1, 2),)  # peers' cells are never re-published as own


def test_a_periodic_digest_repairs_a_lost_message() -> None:
    sender, receiver = Member(1, digest=4), Member(0)
    receiver.team.merge(sender.message(1.0), 1.0)  # the sender hears nobody: no map is due
    sender.fly([3.5, 4.5, 0.5])
    sender.message(1.5)  # lost on the way: its delta never arrives
    assert (3, 4, 0) not in receiver.explored()
    carried = []
    for k in range(3):
        msg = sender.message(2.0 + 0.5 * k)
        carried.append(msg.explored_map is not None)
        receiver.team.merge(msg, 2.0 + 0.5 * k)
    assert carried == [False, True, False]  # every 4th own message: seq 3
    assert (3, 4, 0) in receiver.explored() and sender.team.maps_sent == {"digest": 1}
    quiet = Member(1, digest=0)
    assert all(quiet.message(float(k)).explored_map is None for k in range(50))


def test_new_and_restarted_peers_get_the_map() -> None:
    team = TeamKnowledge(PAPER, own_uav=0, map_digest_steps=0)

    def carries(k: int) -> str | None:
        msg = team.team_message(k, float(k), np.zeros(3), np.zeros(3), "searching")
        return team.last_map_reason if msg.explored_map is not None else None

    team.peer_alive(1, True)  # a token appears: a new peer
    assert carries(0) == "new_peer" and carries(1) is None
    peer = dict(uav=2, stamp_s=5.0, pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0), status="searching")
    team.merge(TeamMessage(seq=40, **peer), heard_s=5.0)  # a first message from a peer never seen
    assert carries(2) == "new_peer"
    team.merge(TeamMessage(seq=41, **{**peer, "stamp_s": 5.5}), heard_s=5.5)
    assert carries(3) is None
    team.merge(TeamMessage(seq=0, **{**peer, "stamp_s": 6.0}), heard_s=6.0)  # lower seq, later: restarted
    assert carries(4) == "peer_restarted"
    team.merge(TeamMessage(seq=1, **{**peer, "stamp_s": 9.0}), heard_s=9.0)  # 3 s of silence
    assert carries(5) == "peer_back"


def test_a_map_of_another_grid_refuses_the_whole_message() -> None:
    team = TeamKnowledge(PAPER, own_uav=0)
    wrong = VisitMap.from_explored(np.ones((20, 20, 3)))
    msg = TeamMessage(uav=1, seq=0, stamp_s=1.0, pos_ned_m=(0.0, 0.0, 0.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                      status="searching", targets_found=(TargetReport((1.0, 1.0, -1.0), id="target-0"),),
                      explored=((1, 1, 1, 1),), explored_map=wrong)
    result = team.merge(msg, heard_s=1.0)
    assert (result.accepted, result.reason) == (False, "map_shape")
    assert team.visits.sum() == 0 and team.found_targets == () and team.peers(1.0) == []


@pytest.mark.parametrize("with_ids", [True, False], ids=["ids", "positions"])
def test_a_target_found_on_both_sides_of_a_partition_is_reported_once(with_ids) -> None:
    targets = [np.asarray(ned(t.position)) for t in PAPER.targets]
    hub, cut = Member(0), Member(3)
    exchange([hub, cut], 1.0)
    hub.team.peer_alive(3, False)

    def found(member: Member, i: int, noise_m: float, now_s: float) -> None:
        member.team.add_found_target(targets[i] + noise_m, now_s, target_id=f"target-{i}" if with_ids else None)

    found(hub, 0, 0.3, 2.0)  # target 0: found by both sides while cut, at slightly different places
    found(cut, 0, -0.4, 2.5)
    found(cut, 1, 0.2, 3.0)  # target 1: only the cut side
    hub.team.peer_alive(3, True)
    for t in (8.0, 8.5, 9.0):
        exchange([hub, cut], t)
    for m in (hub, cut):
        assert len(m.team.found_targets) == 2, m.team.found_targets
        reported = np.array([r.pos_ned_m for r in m.message(9.5).targets_found])
        d = np.linalg.norm(reported[:, None, :] - np.array(targets[:2])[None, :, :], axis=2)
        assert sorted(d.argmin(axis=1).tolist()) == [0, 1] and d.min(axis=1).max() < 1.0
    assert {t.found_by for t in hub.team.found_targets} == {0, 3}  # target 1 came from the cut side


def test_bad_digest_setting_refused() -> None:
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="map_digest_steps"):
            TeamKnowledge(PAPER, own_uav=0, map_digest_steps=bad)  # type: ignore[arg-type]
