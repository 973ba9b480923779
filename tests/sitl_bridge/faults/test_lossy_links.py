"""20% packet loss and 50 ms jitter on every MAVLink link (issue 6, "Faults").

The server sends to a seeded lossy relay (``python -m sitl_bridge.tools.relay``), which
forwards to the agents and back: each datagram, both ways, is dropped with probability 0.2,
else delayed uniform 0-100 ms (netem's ``loss 20% delay 50ms 50ms``; wall milliseconds, at
speed 2, so twice as harsh in simulated time). The paper swarm still completes its mission:
every target found in world truth, no collision, every agent ending ``complete``. The relay's
own counters show the faults were there (loss near 20% each way, mean delay near 50 ms).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sitl_bridge.tools.relay import FaultModel
from tests.harness.fault_checks import (
    all_targets_found,
    assert_no_orphans,
    assert_team_knowledge_right,
    decisions,
    processes_of,
    summary,
)
from tests.harness.fault_swarm import FaultSwarm, FaultSwarmConfig
from tests.harness.swarm_harness import paper_policy
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(480)]
SPEED = 2.0


def test_mission_completes_through_20_percent_loss_and_50_ms_jitter(tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm = FaultSwarm(FaultSwarmConfig(out_dir=tmp_path / "run", policy=policy, speed=SPEED,
                                        relay=FaultModel(loss=0.2, jitter_ms=50.0), relay_seed=6))
    seen = []
    try:
        swarm.open()
        swarm.start_all()
        wait_until(lambda: len(decisions(swarm.agent_records(0, 0))) >= 3, 120, "uav 0 deciding")
        seen = processes_of(swarm)
        wait_until(lambda: all(c.poll() is not None for c in swarm.all_agents()), 300, "every agent to finish")
        summaries = [summary(swarm.agent_records(uav, 0)) for uav in range(swarm.n)]
        assert_team_knowledge_right(swarm)
    finally:
        swarm.close()
    assert_no_orphans(swarm, seen)
    print("agents:", [(s["outcome"], s["steps"], s["link_losses"]) for s in summaries])  # noqa: T201
    for uav, end in enumerate(summaries):
        assert end is not None and end["outcome"] == "complete", (uav, end)
        assert swarm.agent(uav).poll() == 0
    assert all_targets_found(swarm)
    stats = json.loads((swarm.out / "stats-0.json").read_text())
    assert stats["crashes"] == 0
    relay = json.loads((swarm.out / "relay.json").read_text())
    print("relay:", relay["links"])  # noqa: T201
    for link in relay["links"]:
        for way in ("to_far", "to_near"):
            counts = link[way]
            n, kept = counts["received"], counts["received"] - counts["dropped"]
            assert n > 200, (way, counts)
            # within 5 standard deviations of the model: Binomial(n, 0.2) drops, and the mean of
            # `kept` uniform 0-100 ms delays (sd 100/sqrt(12) ms each)
            assert abs(counts["dropped"] - 0.2 * n) <= 5 * math.sqrt(n * 0.2 * 0.8), (way, counts)
            assert abs(counts["mean_delay_ms"] - 50.0) <= 5 * (100 / math.sqrt(12)) / math.sqrt(kept), (way, counts)
