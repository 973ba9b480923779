"""A hostile zenoh peer inside a flying swarm (issue 6, "Faults").

While a paper swarm flies, one more zenoh peer joins the swarm's mesh (connected to the hub,
listening like the agents, so gossip links it to every agent) and publishes, in rounds,
garbage, oversized, wrong-schema, bad-field, stale, future-dated and spoofed team messages on
every UAV's team key, a team message from a UAV the team lacks, and garbage, stale and future
radar scans on every UAV's radar key (:mod:`tests.harness.hostile_peer`; every one that parses
names a fake target). Each agent drops and counts every one by reason (its summary's
``bus.dropped``: everything sent in the counted rounds and at most one warm-up round more
where no honest traffic could add to the count, at least that for ``stale`` / ``future``),
nothing crashes (every agent ends ``complete``), and team knowledge stays right (the true
targets only; all found in world truth).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from sitl_bridge.bus.config import zenoh_config
from tests.harness.fault_checks import (
    all_targets_found,
    assert_no_orphans,
    assert_team_knowledge_right,
    decisions,
    processes_of,
    summary,
)
from tests.harness.fault_swarm import FaultSwarm, FaultSwarmConfig
from tests.harness.hostile_peer import (
    NOT_A_MEMBER_REASON,
    RADAR_CLASSES,
    TEAM_CLASSES,
    not_a_member,
    radar_attack,
    team_attack,
)
from tests.harness.swarm_harness import paper_policy
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(480)]
SPEED = 4.0
ROUNDS = 8
EXACT = ("decode", "oversized", "schema", "invalid", "spoofed")


def _attack(swarm: FaultSwarm, session, rng: np.random.Generator,  # type: ignore[no-untyped-def]
            rounds: int = ROUNDS) -> Counter:
    """``rounds`` rounds of every class; returns what each agent must have dropped, by reason."""
    expected = Counter()
    for _ in range(rounds):
        now_s = swarm.swarm_time(time.time())
        for uav in range(swarm.n):
            for cls, key, payload in team_attack(swarm.swarm_id, uav, swarm.n, now_s, rng):
                session.put(key, payload)
                expected[TEAM_CLASSES[cls]] += swarm.n - 1  # every agent but the key's own one
                expected["own_echo"] += 1
            for cls, key, payload in radar_attack(swarm.swarm_id, uav, now_s, rng):
                session.put(key, payload)
                expected[RADAR_CLASSES[cls]] += 1  # only the key's agent subscribes
        _, key, payload = not_a_member(swarm.swarm_id, swarm.n, now_s)
        session.put(key, payload)
        expected[NOT_A_MEMBER_REASON] += swarm.n
        time.sleep(0.2)
    # per agent: own_echo counts only the key's own agent; the rest were spread over n agents
    return Counter({reason: count // swarm.n for reason, count in expected.items()})


def test_hostile_peer_messages_are_dropped_counted_and_change_nothing(tmp_path: Path) -> None:
    import zenoh

    policy = paper_policy(tmp_path.parent)
    swarm = FaultSwarm(FaultSwarmConfig(out_dir=tmp_path / "run", policy=policy, speed=SPEED))
    seen, session = [], None
    try:
        swarm.open()
        swarm.start_all()
        for uav in range(swarm.n):
            wait_until(lambda u=uav: len(decisions(swarm.agent_records(u, 0))) >= 2, 150, f"uav {uav} deciding")
        seen = processes_of(swarm)
        session = zenoh.open(zenoh_config(connect=[swarm.hub], listen=["tcp/127.0.0.1:0"], multicast_scouting=False))
        # the hub, the server and four agents: linked to all of them, so nothing needs routing
        wait_until(lambda: len(list(session.info.peers_zid())) >= swarm.n + 2, 30, "the hostile peer in the mesh")
        rng = np.random.default_rng(66)
        # One warm-up round first: the mesh links exist, but a subscriber's route can still be
        # settling for the very first puts; the counted rounds follow it.
        warm_up = _attack(swarm, session, rng, rounds=1)
        expected = _attack(swarm, session, rng)
        wait_until(lambda: all(c.poll() is not None for c in swarm.all_agents()), 300, "every agent to finish")
        assert_team_knowledge_right(swarm)
        hub_dropped = swarm.watcher.snapshot().dropped
    finally:
        if session is not None:
            session.close()
        swarm.close()
    assert_no_orphans(swarm, seen)
    print("expected drops per agent:", dict(expected))  # noqa: T201
    for uav in range(swarm.n):
        end = summary(swarm.agent_records(uav, 0))
        assert end is not None and end["outcome"] == "complete", (uav, end)
        assert swarm.agent(uav).poll() == 0
        dropped = end["bus"]["dropped"]
        print(f"uav {uav} dropped:", {k: v for k, v in dropped.items() if v})  # noqa: T201
        for reason, count in expected.items():
            if reason in EXACT:  # every counted round, plus at most the warm-up round
                assert count <= dropped[reason] <= count + warm_up[reason], (uav, reason, dropped)
            else:
                assert dropped[reason] >= count, (uav, reason, dropped)
        assert dropped["internal"] == 0
        assert end["targets_found"] == len(swarm.scenario.targets)
    assert all_targets_found(swarm)
    # the hub's watcher validates the team key too (it has no own key and no team limits)
    for reason in ("decode", "spoofed"):
        assert ROUNDS * swarm.n <= hub_dropped.get(reason, 0) <= (ROUNDS + 1) * swarm.n, hub_dropped
