"""A partition: one host's zenoh link cut mid-mission, then restored (issue 15).

Two network namespaces stand for two hosts: the hub runs the zenoh router, the autopilot
server, a world recorder and every agent but UAV 3; host ``cut`` runs agent 3. The cut host
reaches the hub over two veth pairs: ``mav`` carries its MAVLink (its radio to its own vehicle,
never cut here) and ``bus`` its zenoh (to the router). The ``bus`` link goes down for 5 wall
seconds while everyone searches (the paper mission, 4 UAVs at speed 2), then up; a 60 s cut
(the ``large`` mission, 8 UAVs flying the lawnmower at speed 1, whose search outlasts the cut)
is marked ``heavy``. Checked, and the timings printed:

- the hub's agents log UAV 3 lost within its liveliness lease (1 s) plus the router's and the
  log's tick, keep deciding and commanding through the cut, and log it alive again after the
  restore;
- agent 3 keeps deciding and commanding on its own (its safety layer, its own map) through
  the cut, and rejoins;
- the maps merge: after the restore each hub agent merges a full map from UAV 3 and UAV 3 one
  from each hub agent (``map`` records), and every agent's final team map holds every cell
  that any UAV flew through during the cut (a team message carries only the visits since the
  sender's previous one, so without the full maps the cut side's cells would never reach the
  hub, nor the hub's the cut side: :class:`sitl_bridge.agent.team.TeamKnowledge`);
- no duplicate and no lost target reports: every agent ends knowing exactly the scenario's
  targets, and world truth has every target found.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.agent.team import visit_cell
from sitl_bridge.bus.visit_map import VisitMap
from sitl_bridge.swarm.report import read_world_log
from tests.harness.netns import Hosts, netns_unavailable
from tests.harness.swarm_harness import REPO, kill_tree, paper_policy, start, swarm_cli
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow]
CLIENT_CONFIG = str(REPO / "sitl_bridge" / "configs" / "agent-via-router.json5")
MAV_HUB, MAV_HOST, BUS_HUB, BUS_HOST = "10.210.0.1", "10.210.0.2", "10.210.0.5", "10.210.0.6"
BIND_BASE, BASE = 24680, 24640  # fixed ports are fine: they exist only inside the namespaces
CUT_UAV, LEASE_S = 3, 1.0
#: wall seconds from the restore until every side has merged the other's full map (generous:
#: the client's reconnection to the router, then one decision step)
MERGE_WITHIN_WALL_S = 15.0
Cell = tuple[int, int, int]


@dataclass(frozen=True)
class Partition:
    """One partition run: the mission (``policy`` None: the shipped paper policy) at ``speed``,
    the bus link of UAV 3's host cut for ``cut_wall_s`` wall seconds."""

    scenario: str
    policy: str | None
    speed: float
    cut_wall_s: float
    max_mission_s: float


PARTITIONS = [
    pytest.param(Partition("paper", None, 2.0, 5.0, 200.0), id="cut-5s", marks=pytest.mark.timeout(400)),
    pytest.param(Partition("large", "lawnmower", 1.0, 60.0, 600.0), id="cut-60s",
                 marks=[pytest.mark.heavy, pytest.mark.timeout(1500)]),
]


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


def _cells_flown(scenario, records: list[dict], t_from: float, t_to: float) -> set[Cell]:  # type: ignore[no-untyped-def]
    """The visit cells a UAV's decisions between two swarm times were taken in."""
    return {visit_cell(scenario, d["pos_ned_m"]) for d in records
            if d["kind"] == "decision" and t_from < d["t_s"] < t_to}


def _final_map(summary: dict) -> set[Cell]:
    explored = VisitMap.from_wire(summary["team_map"]["map"]).explored()
    return {(int(a), int(b), int(c)) for a, b, c in np.argwhere(explored)}


def _lost_at(records: list[dict], t_cut: float) -> float | None:
    """Swarm time at which this agent's log first says the cut UAV's token went away after
    ``t_cut`` (None: not yet)."""
    return next((r["t_s"] for r in records if r["kind"] == "bus" and r.get("peer") == CUT_UAV
                 and r.get("alive") is False and r["t_s"] > t_cut), None)


def _first_map_from(records: list[dict], peer: int, after_s: float) -> float | None:
    return next((r["t_s"] for r in records if r["kind"] == "map" and r.get("peer") == peer and r["t_s"] > after_s),
                None)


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


@pytest.mark.parametrize("run", PARTITIONS)
def test_a_cut_host_is_lost_within_the_lease_keeps_flying_rejoins_and_merges(hosts: Hosts, tmp_path: Path,
                                                                             run: Partition) -> None:
    scenario = load_scenario(run.scenario)
    n_uav, speed = scenario.n_uav, run.speed
    policy = run.policy or paper_policy(tmp_path.parent)
    swarm_id, epoch = f"cut-{uuid.uuid4().hex[:8]}", time.time()
    procs: list[subprocess.Popen] = []
    logs = {uav: tmp_path / f"agent{uav}.jsonl" for uav in range(n_uav)}
    try:
        procs.append(start(hosts.run_in("hub", swarm_cli("router", "--listen", "tcp/0.0.0.0:7447")),
                           tmp_path / "router.out"))
        wait_until(lambda: "listening" in (tmp_path / "router.out").read_text(), 30, "the router")
        common = ["--speed", repr(speed), "--clock-epoch", repr(epoch), "--swarm-id", swarm_id,
                  "--zenoh-config", CLIENT_CONFIG]
        procs.append(start(hosts.run_in("hub", swarm_cli(
            "view", "--swarm-id", swarm_id, "--zenoh-config", CLIENT_CONFIG, "--zenoh-connect", "tcp/127.0.0.1:7447",
            "--record", str(tmp_path / "world.jsonl"), "--quiet")), tmp_path / "view.out"))
        procs.append(start(hosts.run_in("hub", swarm_cli(
            "sitl", "--scenario", run.scenario, *common, "--bind-base-port", str(BIND_BASE), "--base-port", str(BASE),
            "--gcs-bind-base-port", "0", "--tlog-dir", str(tmp_path / "tlogs"), "--world-hz", "10",
            "--zenoh-connect", "tcp/127.0.0.1:7447")), tmp_path / "sitl.out"))
        agents = {}
        for uav in range(n_uav):
            cut = uav == CUT_UAV
            agents[uav] = start(hosts.run_in("cut" if cut else "hub", swarm_cli(
                "agent", "--uav", str(uav), "--scenario", run.scenario, "--policy", policy, *common,
                "--connect", f"udpout://{MAV_HUB if cut else '127.0.0.1'}:{BIND_BASE + uav}",
                "--zenoh-connect", f"tcp/{BUS_HUB if cut else '127.0.0.1'}:7447",
                "--max-mission-s", repr(run.max_mission_s), "--log", str(logs[uav]), "--arm")),
                tmp_path / f"agent{uav}.out")
            procs.append(agents[uav])
        wait_until(lambda: all(len(_decisions(p)) >= 4 for p in logs.values()), 150, "every agent's first decisions")
        cut_unix = time.time()
        hosts.set_link("cut", "bus", up=False)
        t_cut_swarm = epoch + (cut_unix - epoch) * speed

        def cut_long_enough() -> bool:  # the cut lasts cut_wall_s, and every peer has seen the cut UAV go
            return time.time() - cut_unix >= run.cut_wall_s and all(
                _lost_at(_records(logs[uav]), t_cut_swarm) is not None for uav in range(n_uav) if uav != CUT_UAV)

        wait_until(cut_long_enough, run.cut_wall_s + 60, f"a {run.cut_wall_s:g} s cut that every peer notices")
        hosts.set_link("cut", "bus", up=True)
        restore_unix = time.time()
        codes = {uav: p.wait(run.max_mission_s / speed + 120) for uav, p in agents.items()}
        for proc in procs[:3]:
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    finally:
        for proc in procs:
            if proc.poll() is None:
                kill_tree(proc)
    t_cut = epoch + (cut_unix - epoch) * speed
    t_restore = epoch + (restore_unix - epoch) * speed
    figures: dict[str, object] = {"cut_swarm_s": (t_restore - t_cut)}
    records = {uav: _records(logs[uav]) for uav in range(n_uav)}
    for uav in range(n_uav):
        summary = records[uav][-1]
        assert summary["kind"] == "summary", (tmp_path / f"agent{uav}.out").read_text()[-800:]
        assert codes[uav] == 0 and summary["mission_complete"] is True, summary
        assert summary["targets_found"] == scenario.n_targets  # no duplicate and no lost report
        during = [d for d in _decisions(logs[uav]) if t_cut < d["t_s"] < t_restore]
        mission_done = any(d["found"] == scenario.n_targets for d in during)
        assert during and (mission_done or all(d["sent"] for d in during)), f"uav {uav} stopped during the cut"
        if uav == CUT_UAV:
            continue
        bus = [r for r in records[uav] if r["kind"] == "bus" and r["peer"] == CUT_UAV]
        lost = _lost_at(records[uav], t_cut)
        back = next((r["t_s"] for r in bus if r["alive"] is True and lost is not None and r["t_s"] > lost), None)
        figures[f"uav{uav}_lost_after_cut_wall_s"] = None if lost is None else (lost - t_cut) / speed
        figures[f"uav{uav}_back_after_restore_wall_s"] = None if back is None else (back - t_restore) / speed
        assert lost is not None and (lost - t_cut) / speed <= LEASE_S + 1.5, figures
        assert back is not None, figures
    _assert_maps_merged(scenario, records, t_cut, t_restore, speed, figures)
    world, _ = read_world_log(tmp_path / "world.jsonl")
    assert world and all(t.found for t in world[-1].targets)
    print("partition figures:", figures)  # noqa: T201


def _assert_maps_merged(scenario, records: dict[int, list[dict]], t_cut: float, t_restore: float,  # type: ignore[no-untyped-def]
                        speed: float, figures: dict[str, object]) -> None:
    """Each side merged the other's full map soon after the restore, and every final team map
    holds every cell flown during the cut (see the module docstring)."""
    hub = [uav for uav in records if uav != CUT_UAV]
    searching_after = [uav for uav in hub if any(d["kind"] == "decision" and d["t_s"] > t_restore
                                                 for d in records[uav])]
    assert searching_after == hub, f"the hub finished before the restore: nobody to merge with ({searching_after})"
    flown = {uav: _cells_flown(scenario, records[uav], t_cut, t_restore) for uav in records}
    during_cut = set().union(*flown.values())
    merged_wall_s = {}
    for uav in hub:
        at = _first_map_from(records[uav], CUT_UAV, t_restore)
        merged_wall_s[f"uav{uav}_from_uav{CUT_UAV}"] = None if at is None else (at - t_restore) / speed
        at = _first_map_from(records[CUT_UAV], uav, t_restore)
        merged_wall_s[f"uav{CUT_UAV}_from_uav{uav}"] = None if at is None else (at - t_restore) / speed
    figures["map_merged_after_restore_wall_s"] = merged_wall_s
    figures["cells_flown_during_cut"] = {f"uav{uav}": len(cells) for uav, cells in flown.items()}
    assert all(v is not None and v <= MERGE_WITHIN_WALL_S for v in merged_wall_s.values()), figures
    for uav in records:
        missing = during_cut - _final_map(records[uav][-1])
        assert not missing, f"uav {uav}'s team map lacks {len(missing)} cells flown during the cut: {sorted(missing)}"
