"""Three agents' team knowledge over real zenoh sessions on loopback: one is cut off (its
session closed) while all keep searching, then comes back; the team maps converge and the
targets found on either side are known to all, each once.

Each agent is driven as the runner drives it every decision step (peers' liveliness, merge the
team messages that arrived, one own visit, publish one team message), with full maps only on
the resynchronisation events (``map_digest_steps=0``: the periodic digest is not what repairs
the partition here). The cut agent keeps flying and building its messages into the void; it is
never told that its peers left (as a host behind a cut link, it only hears them fall silent).
"""

from __future__ import annotations

import time
import uuid

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.scenario import load_scenario
from sitl_bridge.agent.team import TeamKnowledge
from sitl_bridge.bus.messages import MessageLimits
from sitl_bridge.bus.session import SwarmBus, zenoh_config
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

PAPER = load_scenario("paper")
LIMITS = MessageLimits(max_uav=PAPER.n_uav, grid_shape=PAPER.space.grid_shape)
Cell = tuple[int, int, int]

pytestmark = pytest.mark.network


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class BusAgent:
    """UAV ``uav``'s team plumbing on its own zenoh session; it flies layer iz = uav of the
    paper grid cell by cell (one new cell per step, never one it visited before, so only a
    message can tell a peer of a cell), and hovers in its cell at the end of the layer or when
    told to."""

    def __init__(self, swarm_id: str, uav: int) -> None:
        self.swarm_id, self.uav = swarm_id, uav
        self.team = TeamKnowledge(PAPER, own_uav=uav, map_digest_steps=0)
        self.bus: SwarmBus | None = None
        self.flown: list[Cell] = []
        self.hovering = False
        self.seq = 0
        gx, gy, _ = PAPER.space.grid_shape
        self._lane = [(ix, iy, uav) for iy in range(gy) for ix in range(gx)]

    def open(self, listen_port: int, connect_ports: list[int]) -> None:
        config = zenoh_config(listen=[endpoint(listen_port)], connect=[endpoint(p) for p in connect_ports],
                              multicast_scouting=False, lease_s=1.0)
        self.bus = SwarmBus(self.swarm_id, self.uav, config=config, limits=LIMITS).open()

    def cut(self) -> None:
        assert self.bus is not None
        self.bus.close()
        self.bus = None

    def step(self) -> None:
        if self.bus is not None:
            for event in self.bus.poll_peer_events():
                self.team.peer_alive(event.uav, event.alive)
            for msg, heard_s in self.bus.poll_team():
                self.team.merge(msg, heard_s)
        if not self.hovering and len(self.flown) < len(self._lane):
            self.flown.append(self._lane[len(self.flown)])
        cell = self.flown[-1]
        pos_ned_m = world_to_ned_m((np.asarray(cell) + 0.5) * PAPER.space.cell_size, PAPER.space.meters_per_unit)
        assert self.team.record_own_position(pos_ned_m) == cell
        msg = self.team.team_message(self.seq, time.time(), pos_ned_m, np.zeros(3), "searching")
        self.seq += 1
        if self.bus is not None:
            self.bus.publish_team(msg)

    def find(self, target: int, offset_m: float) -> None:
        """The own radar found scenario target ``target``, ``offset_m`` off on each axis (noise)."""
        pos_ned_m = world_to_ned_m(np.asarray(PAPER.targets[target].position), PAPER.space.meters_per_unit)
        self.team.add_found_target(pos_ned_m + offset_m, time.time(), target_id=f"target-{target}")

    def explored(self) -> set[Cell]:
        return {(int(a), int(b), int(c)) for a, b, c in np.argwhere(self.team.visits > 0)}

    def close(self) -> None:
        if self.bus is not None:
            self.cut()


def run_until(agents: list[BusAgent], done, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    """Step every agent (one decision step each, about every 50 ms) until ``done()`` holds."""
    def step_and_check() -> bool:
        for agent in agents:
            agent.step()
        return bool(done())
    wait_until(step_and_check, timeout_s, what)


def test_a_cut_agent_and_its_peers_merge_their_maps_when_it_returns() -> None:
    sid = f"test-{uuid.uuid4().hex[:12]}"
    agents = [BusAgent(sid, uav) for uav in range(3)]
    hub, cut = agents[:2], agents[2]
    ports = [free_tcp_port() for _ in agents]
    try:
        for k, agent in enumerate(agents):
            agent.open(ports[k], ports[:k])
        run_until(agents, lambda: all(len(a.team.peers(time.time())) == 2 for a in agents), 30,
                  "every agent hearing both peers")

        cut.cut()
        hub[0].find(0, 0.3)  # target 0 found on both sides of the cut, target 1 only by the cut agent
        cut.find(0, -0.4)
        cut.find(1, 0.2)
        cut_from = len(cut.flown)
        hub_from = [len(a.flown) for a in hub]
        run_until(agents, lambda: (all(not p.alive for a in hub for p in a.team.peers(time.time(), True) if p.uav == 2)
                                   and cut.team.stale_peers(time.time()) == [0, 1] and len(cut.flown) - cut_from >= 10),
                  30, "the hub losing the cut agent's liveliness and the cut agent hearing silence")
        cut_cells = set(cut.flown[cut_from:])
        hub_cells = {c for a, start in zip(hub, hub_from, strict=True) for c in a.flown[start:]}
        assert not cut_cells & hub[0].explored() and not hub_cells & cut.explored()  # really cut off

        heal_wall_s = time.monotonic()
        cut.open(free_tcp_port(), ports[:2])
        before_heal = {c for a in agents for c in a.flown}
        run_until(agents, lambda: all(before_heal <= a.explored() for a in agents), 30,
                  lambda: f"the maps merging: missing {[len(before_heal - a.explored()) for a in agents]}")
        merged_after_s = time.monotonic() - heal_wall_s

        for agent in agents:  # then hover: the last deltas arrive and every map is the same
            agent.hovering = True
        union = {c for a in agents for c in a.flown}
        run_until(agents, lambda: all(a.explored() == union for a in agents), 30, "identical team maps")
    finally:
        for agent in agents:
            agent.close()
    for agent in agents:  # each target reported once, the cut agent's find heard by all
        assert sorted(t.id for t in agent.team.found_targets) == ["target-0", "target-1"], agent.team.found_targets
        assert agent.team.maps_sent["peer_back"] >= 1, agent.team.maps_sent
        assert agent.team.maps_merged >= 1
    assert sum(a.team.map_cells_learned for a in hub) >= 2 * len(cut_cells)  # from the cut agent's map
    assert cut.team.map_cells_learned >= len(hub_cells)
    print(f"cut {len(cut_cells)} cells on the cut side, {len(hub_cells)} on the hub; "  # noqa: T201
          f"maps merged {merged_after_s * 1e3:.0f} ms after the session reopened")
