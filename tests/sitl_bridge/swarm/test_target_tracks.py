"""Moving targets' tracks in what a swarm run writes: the server's world truth over real zenoh,
recorded by the launcher's own watcher and recorder into world.jsonl, read back as tracks at
the targets' speed; and the pictures draw a track for each target that moved."""

from __future__ import annotations

import threading
import uuid
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sitl_bridge.bus.messages import TargetTruth, WorldMessage
from sitl_bridge.bus.session import SwarmFeed, zenoh_config
from sitl_bridge.sitl.fleet import FleetConfig
from sitl_bridge.sitl.radar import WorldPublisher
from sitl_bridge.sitl.server import ServerConfig, SitlServer
from sitl_bridge.sitl.world_truth import ScenarioWorld
from sitl_bridge.swarm.plots import draw_target_tracks, plots_available, target_tracks
from sitl_bridge.swarm.report import read_world_log
from sitl_bridge.swarm.watch import SwarmWatcher, WorldRecorder
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

MOVING = load_scenario("moving-targets")  # 6 targets on a random walk at 0.1 units (1 m) per 0.5 s step


@pytest.mark.network
def test_world_jsonl_records_each_moving_targets_track_at_its_speed(tmp_path: Path) -> None:
    sid = f"test-{uuid.uuid4().hex[:12]}"
    hub = f"tcp/127.0.0.1:{free_tcp_port()}"
    path = tmp_path / "world.jsonl"
    recorder = WorldRecorder(path)
    with SwarmWatcher(sid, config=zenoh_config(listen=[hub], multicast_scouting=False), on_world=recorder) as watcher, \
            SwarmFeed(sid, config=zenoh_config(connect=[hub], multicast_scouting=False)) as feed:
        world = ScenarioWorld(MOVING, np.random.default_rng(0))
        publisher = WorldPublisher(feed, world, np.random.default_rng(1), radar_hz=0.0, world_hz=10.0)
        config = ServerConfig(FleetConfig(MOVING, 1), speed=4.0, bind_host="127.0.0.1", bind_base_port=0,
                              target_ports=(free_tcp_port(),))
        server = SitlServer(config, world=world, publisher=publisher)
        thread = threading.Thread(target=server.serve, daemon=True)
        thread.start()
        try:
            wait_until(lambda: watcher.snapshot().worlds_seen >= 80, 60, "80 world messages (8 simulated s)")
        finally:
            server.stop()
            thread.join(10)
            server.close()
    recorder.close()
    messages, refused = read_world_log(path)
    assert refused == 0 and len(messages) >= 80
    tracks = target_tracks(messages)  # (M, 6, 3) east, north, up metres
    assert tracks.shape == (len(messages), 6, 3) and np.isfinite(tracks).all()
    stamps = np.array([m.stamp_s for m in messages])
    assert np.all(np.diff(stamps) > 0)
    path_m = np.linalg.norm(np.diff(tracks, axis=0), axis=2).sum(axis=0)  # (6,)
    speed_m_s = MOVING.random_layout.target_speed * MOVING.space.meters_per_unit / MOVING.space.step_s  # 2 m/s
    # straight legs between steps: the path is the walk's, less what a wall reflection cuts off
    np.testing.assert_array_less(path_m, 1.02 * speed_m_s * (stamps[-1] - stamps[0]) + 0.5)
    assert np.all(path_m > 0.7 * speed_m_s * (stamps[-1] - stamps[0]))


def _world(k: int, moving: bool) -> WorldMessage:
    at = (20.0 + 2.0 * k, 30.0, -15.0) if moving else (20.0, 30.0, -15.0)
    return WorldMessage(stamp_s=float(k), targets=(TargetTruth(at, False), TargetTruth((90.0, 90.0, -10.0), k > 5)))


@pytest.mark.skipif(not plots_available(), reason="matplotlib is not installed (the plot extra)")
@pytest.mark.parametrize("moving", [True, False])
def test_the_pictures_draw_a_track_only_for_targets_that_moved(moving: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    messages = [_world(k, moving) for k in range(10)]
    tracks = target_tracks(messages)
    np.testing.assert_allclose(tracks[-1, 0], (30.0, 38.0 if moving else 20.0, 15.0))  # east, north, up
    fig, ax = plt.subplots()
    try:
        draw_target_tracks(ax, tracks, three_d=False)
        lines = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
        assert len(lines) == (1 if moving else 0)
        if moving:
            np.testing.assert_allclose(lines[0].get_xydata()[[0, -1]], [[30.0, 20.0], [30.0, 38.0]])
    finally:
        plt.close(fig)
