"""``swarmsearch swarm`` end to end on the paper scenario (real server, agents, MAVLink, zenoh),
with the report checked against the recorded world truth, and ``swarmsearch view --once``
run against the flying swarm."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.swarm.tlogs import read_tlog
from tests.harness.swarm_harness import (
    alive,
    decisions_logged,
    kill_tree,
    paper_policy,
    start,
    swarm_cli,
    wait_recording_descendants,
)
from tests.harness.waiting import wait_until

pytestmark = [pytest.mark.network, pytest.mark.timeout(400)]
SPEED = 4.0
REQUIRED_KEYS = ("success", "targets_found", "targets_total", "time_to_find_all_s", "collisions",
                 "min_separation_m", "path_length_m", "failsafe_events")


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    policy = paper_policy(tmp_path_factory.getbasetemp())
    out = tmp_path_factory.mktemp("swarm-paper")
    proc = start(swarm_cli("swarm", "--scenario", "paper", "--policy", policy, "--speed", str(SPEED),
                           "--out", str(out / "run")), out / "launcher.out")
    seen: dict[int, object] = {}
    view = None
    try:
        first = wait_until(lambda: (out / "launcher.out").read_text().strip(), 30, "the launcher's first line")
        swarm_id = re.search(r"swarm id (\S+);", first).group(1)
        hub = re.search(r"--zenoh-connect (\S+)", first).group(1)
        wait_until(lambda: all(decisions_logged(out / "run" / f"agent{i}.jsonl") >= 2 for i in range(4)), 90,
                 "every agent's first decisions (each has published team messages by then)")
        view = subprocess.run(swarm_cli("view", "--swarm-id", swarm_id, "--zenoh-connect", hub, "--no-multicast",
                                        "--once", "--scenario", "paper"),
                              check=False, capture_output=True, text=True, timeout=60)
        rc = wait_recording_descendants(proc, 180, seen)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    report = json.loads((out / "run" / "report.json").read_text())
    return {"rc": rc, "out": out / "run", "report": report, "children": list(seen.values()), "view": view}


def _world(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "world.jsonl").read_text().splitlines()]


def test_swarm_succeeds_and_report_has_the_required_keys(paper_run: dict) -> None:
    report = paper_run["report"]
    assert paper_run["rc"] == 0, report
    for key in REQUIRED_KEYS:
        assert key in report, key
    assert report["success"] is True
    assert report["agents_failed"] == []
    assert report["run"]["stop_reason"] == "all agents finished"
    assert all(a["outcome"] == "complete" and a["exit_code"] == 0 for a in report["agents"])


def test_report_agrees_with_the_recorded_world_truth(paper_run: dict) -> None:
    report, out = paper_run["report"], paper_run["out"]
    world = _world(out)
    scenario = load_scenario("paper")
    assert len(world) == report["world_messages"] > 100
    last_found = [t["found"] for t in world[-1]["targets"]]
    assert report["targets_total"] == len(last_found) == scenario.n_targets
    assert report["targets_found"] == sum(last_found) == scenario.n_targets
    first_all = next(m["stamp_s"] for m in world if all(t["found"] for t in m["targets"]))
    assert report["time_to_find_all_s"] == pytest.approx(first_all - world[0]["stamp_s"])
    stats = json.loads((out / "stats.json").read_text())
    assert report["collisions"] == stats["crashes"] == 0
    pos = np.array([[v["pos_ned_m"] for v in sorted(m["vehicles"], key=lambda v: v["uav"])] for m in world])
    duration_s = world[-1]["stamp_s"] - world[0]["stamp_s"]
    max_speed = scenario.speed_m_s
    for i, length in enumerate(report["path_length_m"]):
        straight = float(np.linalg.norm(pos[-1, i] - pos[0, i]))
        assert straight > 50.0  # every UAV flew north through the space
        assert straight - 1e-6 <= length <= 1.2 * max_speed * duration_s + 40.0  # climb at up to 3 m/s
    aloft = pos[:, :, 2] < -1.0
    gaps = [np.linalg.norm(f[a][:, None] - f[a][None], axis=2)[np.triu_indices(a.sum(), 1)].min()
            for f, a in zip(pos, aloft, strict=True) if a.sum() >= 2]
    assert report["min_separation_m"] == pytest.approx(min(gaps))
    assert report["min_separation_m"] > scenario.uav.separation * scenario.space.meters_per_unit
    assert report["failsafe_events"] == []


def test_run_folder_holds_pictures_tlogs_and_agent_logs(paper_run: dict) -> None:
    out, report = paper_run["out"], paper_run["report"]
    for name in ("trajectories_3d.png", "trajectories_top.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        assert str(out / name) in report["pictures"]
    for i in range(4):
        records = [json.loads(x) for x in (out / f"agent{i}.jsonl").read_text().splitlines()]
        assert records[-1]["kind"] == "summary" and records[-1]["mission_complete"] is True
        tlog = read_tlog(out / "tlogs" / f"vehicle{i + 1}.tlog", i + 1)
        # the positive control of the dry-run test: a flying agent's arming and setpoints show up
        assert tlog.commands_received.get(400, 0) >= 1  # MAV_CMD_COMPONENT_ARM_DISARM
        assert tlog.setpoints_received.get("SET_POSITION_TARGET_LOCAL_NED", 0) > 20
        assert any(t.text == "Armed" for t in tlog.texts)


def test_no_child_process_is_left_behind(paper_run: dict) -> None:
    children = paper_run["children"]
    assert len(children) >= 5  # the server and four agents were seen running
    assert alive(children) == []


def test_view_once_draws_the_flying_swarm(paper_run: dict) -> None:
    view = paper_run["view"]
    assert view.returncode == 0, view.stderr
    text = view.stdout
    assert re.search(r"targets found \d/3, 4 UAVs, 3 obstacles", text)
    lines = text.splitlines()
    border = [i for i, line in enumerate(lines) if line.startswith("+---")]
    assert len(border) == 2 and border[1] - border[0] == 31  # 30 map rows by default
    map_text = "\n".join(lines[border[0]:border[1]])
    assert "#" in map_text and ("T" in map_text or "*" in map_text)
    assert all(str(i) in map_text for i in range(4))
    rows = [line for line in lines if re.match(r"\s+[0-3] (starting|searching|done|holding)", line)]
    assert len(rows) == 4
