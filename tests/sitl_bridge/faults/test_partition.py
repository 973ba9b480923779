"""A partition: one host's zenoh link cut for 5 s mid-mission, then restored (issue 15).

Two network namespaces stand for two hosts: the hub runs the zenoh router, the autopilot
server, a world recorder and agents 0-2; host ``cut`` runs agent 3. The cut host reaches the
hub over two veth pairs: ``mav`` carries its MAVLink (its radio to its own vehicle, never cut
here) and ``bus`` its zenoh (to the router). The ``bus`` link goes down for 5 wall seconds
while everyone searches, then up. Checked, and the timings printed:

- agents 0-2 log UAV 3 lost within its liveliness lease (1 s) plus the router's and the log's
  tick, keep deciding and commanding through the cut, and log it alive again after the
  restore;
- agent 3 keeps deciding and commanding on its own (its safety layer, its own map) through
  the cut, and rejoins;
- no duplicate and no lost target reports: every agent ends knowing exactly the scenario's
  targets, and world truth has every target found.

Explored cells: a team message carries the sender's visits since its previous message, so
the cells UAV 3 explored while cut never reach its peers (nothing re-sends them on return);
this test reports it and does not assert the merge (see the issue's report).
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from sitl_bridge.swarm.report import read_world_log
from tests.harness.netns import Hosts, netns_unavailable
from tests.harness.swarm_harness import REPO, kill_tree, paper_policy, start, swarm_cli
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(400)]
CLIENT_CONFIG = str(REPO / "sitl_bridge" / "configs" / "agent-via-router.json5")
MAV_HUB, MAV_HOST, BUS_HUB, BUS_HOST = "10.210.0.1", "10.210.0.2", "10.210.0.5", "10.210.0.6"
BIND_BASE, BASE = 24680, 24640  # fixed ports are fine: they exist only inside the namespaces
SPEED, CUT_UAV, CUT_WALL_S, LEASE_S = 2.0, 3, 5.0, 1.0


def _records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # the line being written
            break
    return out


def _decisions(path: Path) -> list[dict]:
    return [r for r in _records(path) if r["kind"] == "decision"]


@pytest.fixture
def hosts():  # type: ignore[no-untyped-def]
    reason = netns_unavailable()
    if reason is not None:
        pytest.skip(reason)
    made = Hosts([("cut", "mav", MAV_HUB, MAV_HOST), ("cut", "bus", BUS_HUB, BUS_HOST)]).open()
    try:
        yield made
    finally:
        made.close()


def test_a_cut_host_is_lost_within_the_lease_keeps_flying_and_rejoins(hosts: Hosts, tmp_path: Path) -> None:
    policy = paper_policy(tmp_path.parent)
    swarm_id, epoch = f"cut-{uuid.uuid4().hex[:8]}", time.time()
    procs: list[subprocess.Popen] = []
    logs = {uav: tmp_path / f"agent{uav}.jsonl" for uav in range(4)}
    try:
        procs.append(start(hosts.run_in("hub", swarm_cli("router", "--listen", "tcp/0.0.0.0:7447")),
                           tmp_path / "router.out"))
        wait_until(lambda: "listening" in (tmp_path / "router.out").read_text(), 30, "the router")
        common = ["--speed", repr(SPEED), "--clock-epoch", repr(epoch), "--swarm-id", swarm_id,
                  "--zenoh-config", CLIENT_CONFIG]
        procs.append(start(hosts.run_in("hub", swarm_cli(
            "view", "--swarm-id", swarm_id, "--zenoh-config", CLIENT_CONFIG, "--zenoh-connect", "tcp/127.0.0.1:7447",
            "--record", str(tmp_path / "world.jsonl"), "--quiet")), tmp_path / "view.out"))
        procs.append(start(hosts.run_in("hub", swarm_cli(
            "sitl", "--scenario", "paper", *common, "--bind-base-port", str(BIND_BASE), "--base-port", str(BASE),
            "--gcs-bind-base-port", "0", "--tlog-dir", str(tmp_path / "tlogs"), "--world-hz", "10",
            "--zenoh-connect", "tcp/127.0.0.1:7447")), tmp_path / "sitl.out"))
        agents = {}
        for uav in range(4):
            cut = uav == CUT_UAV
            agents[uav] = start(hosts.run_in("cut" if cut else "hub", swarm_cli(
                "agent", "--uav", str(uav), "--scenario", "paper", "--policy", policy, *common,
                "--connect", f"udpout://{MAV_HUB if cut else '127.0.0.1'}:{BIND_BASE + uav}",
                "--zenoh-connect", f"tcp/{BUS_HUB if cut else '127.0.0.1'}:7447", "--max-mission-s", "200",
                "--log", str(logs[uav]), "--arm")), tmp_path / f"agent{uav}.out")
            procs.append(agents[uav])
        wait_until(lambda: all(len(_decisions(p)) >= 4 for p in logs.values()), 150, "every agent's first decisions")
        cut_unix = time.time()
        hosts.set_link("cut", "bus", up=False)
        time.sleep(CUT_WALL_S)  # the partition itself lasts this long
        hosts.set_link("cut", "bus", up=True)
        restore_unix = time.time()
        codes = {uav: p.wait(300) for uav, p in agents.items()}
        for proc in procs[:3]:
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    finally:
        for proc in procs:
            if proc.poll() is None:
                kill_tree(proc)
    t_cut = epoch + (cut_unix - epoch) * SPEED
    t_restore = epoch + (restore_unix - epoch) * SPEED
    figures: dict[str, object] = {"cut_swarm_s": (t_restore - t_cut)}
    for uav in range(4):
        records = _records(logs[uav])
        summary = records[-1]
        assert summary["kind"] == "summary", (tmp_path / f"agent{uav}.out").read_text()[-800:]
        assert codes[uav] == 0 and summary["mission_complete"] is True, summary
        assert summary["targets_found"] == 3  # no duplicate and no lost report
        during = [d for d in _decisions(logs[uav]) if t_cut < d["t_s"] < t_restore]
        mission_done = any(d["found"] == 3 for d in during)
        assert during and (mission_done or all(d["sent"] for d in during)), f"uav {uav} stopped during the cut"
        if uav == CUT_UAV:
            continue
        bus = [r for r in records if r["kind"] == "bus" and r["peer"] == CUT_UAV]
        lost = next((r["t_s"] for r in bus if r["alive"] is False and r["t_s"] > t_cut), None)
        back = next((r["t_s"] for r in bus if r["alive"] is True and lost is not None and r["t_s"] > lost), None)
        figures[f"uav{uav}_lost_after_cut_wall_s"] = None if lost is None else (lost - t_cut) / SPEED
        figures[f"uav{uav}_back_after_restore_wall_s"] = None if back is None else (back - t_restore) / SPEED
        assert lost is not None and (lost - t_cut) / SPEED <= LEASE_S + 1.5, figures
        assert back is not None, figures
    world, _ = read_world_log(tmp_path / "world.jsonl")
    assert world and all(t.found for t in world[-1].targets)
    print("partition figures:", figures)  # noqa: T201
