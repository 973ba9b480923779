"""The server's world: obstacles and targets move as in the simulator (interpolated between
steps), flying into an obstacle crashes, the simulated radar sees what the scenario's
sensing says, and radar and world truth arrive over real zenoh sessions."""

import math
import threading
import uuid

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.layout import reset_worlds
from sim.motion import move_objects
from sim.scenario import load_scenario
from sim.state import allocate_state
from sitl_bridge.bus.messages import decode_radar, decode_world, encode
from sitl_bridge.sitl.fleet import FleetConfig
from sitl_bridge.sitl.radar import WorldPublisher, scan, world_message
from sitl_bridge.sitl.server import ServerConfig, SitlServer
from sitl_bridge.sitl.world_truth import ScenarioWorld
from tests.harness.ports import free_tcp_port
from tests.harness.sitl_harness import FleetHarness
from tests.harness.waiting import wait_until

PAPER = load_scenario("paper")


def test_world_matches_sim_motion_at_steps_and_interpolates_between():
    world = ScenarioWorld(PAPER, np.random.default_rng(0))
    ref = allocate_state(PAPER, 1)
    reset_worlds(PAPER, ref, np.array([0]), np.random.default_rng(0))
    size = np.asarray(PAPER.space.size)
    positions = [ref.obstacle_pos[0].copy()]
    for _ in range(4):
        move_objects(ref.obstacle_pos, ref.obstacle_vel, ref.obstacle_radius, ref.obstacle_motion,
                     ref.obstacle_speed, ref.obstacle_turn_sigma, size, np.random.default_rng(1),
                     ref.obstacle_waypoints, ref.obstacle_to_second)
        positions.append(ref.obstacle_pos[0].copy())
    step = PAPER.space.step_s
    for k in range(4):
        np.testing.assert_allclose(world.obstacle_pos_world(), positions[k], atol=1e-9)
        for _ in range(5):
            world.advance(step / 10)
        np.testing.assert_allclose(world.obstacle_pos_world(), (positions[k] + positions[k + 1]) / 2, atol=1e-9)
        for _ in range(5):
            world.advance(step / 10)
    assert not np.allclose(positions[0], positions[4])  # p_o2 patrols
    centres, radii = world.obstacles_ned_m()
    np.testing.assert_allclose(centres, world_to_ned_m(world.obstacle_pos_world(), 10.0))
    np.testing.assert_allclose(radii, 5.0)
    speed = np.linalg.norm(world.obstacle_vel_ned_m_s(), axis=1)
    patrol = PAPER.obstacles[1]
    assert patrol.motion == "patrol"
    assert speed[1] == pytest.approx(patrol.speed * PAPER.space.meters_per_unit / PAPER.space.step_s)
    assert speed[0] == 0.0


def test_flying_into_a_scenario_obstacle_crashes():
    h = FleetHarness(world=ScenarioWorld(PAPER, np.random.default_rng(0)))
    h.airborne_at(15.0)  # p_o1 sits at (3, 2, 1.5) units: NED (20, 30, -15) m, radius 5 m
    n, e, _ = h.pos()
    dn, de = 20.0 - n, 30.0 - e
    scale = 3.0 / math.hypot(dn, de)
    h.velocity(dn * scale, de * scale, 0.0)
    h.set_mode(6)
    h.run_until(lambda: h.ap().state.crashed, 20.0, every=lambda: h.velocity(dn * scale, de * scale, 0.0))
    assert "Crash: collided with obstacle 0" in h.ap().state.texts
    assert math.dist(h.pos()[:2], (20.0, 30.0)) == pytest.approx(5.0, abs=0.3)


def test_radar_sees_obstacles_and_targets_in_range_with_noise(make_scenario):
    sc = make_scenario(sensing={"obstacle_detection_prob": 1.0, "target_detection_prob": 1.0,
                                "position_noise_sigma": 0.05})
    world = ScenarioWorld(sc, np.random.default_rng(0))
    # vehicle 0 beside p_o1 (3, 2, 1.5), vehicle 1 beside target p_T2 (7, 13, 2), vehicle 2 crashed there too
    pos = world_to_ned_m(np.array([[3.0, 3.2, 1.5], [7.0, 12.0, 2.0], [7.0, 12.0, 2.0]]), 10.0)
    msgs = scan(world, pos, np.array([True, True, False]), 1_700_000_000.0, np.random.default_rng(5))
    assert [m.uav for m in msgs] == [0, 1, 2]
    obstacles = [d for d in msgs[0].detections if d.kind == "obstacle"]
    assert len(obstacles) == 1
    assert np.linalg.norm(np.subtract(obstacles[0].pos_ned_m, (20.0, 30.0, -15.0))) < 3.0  # sigma 0.5 m
    assert obstacles[0].radius_m == pytest.approx(5.0) and obstacles[0].pos_sigma_m == pytest.approx(0.5)
    targets = [d for d in msgs[1].detections if d.kind == "target"]
    assert len(targets) == 1
    assert np.linalg.norm(np.subtract(targets[0].pos_ned_m, (130.0, 70.0, -20.0))) < 3.0
    assert targets[0].sensor_id == "target-1"  # the target's index: a moving one found twice is one target
    assert msgs[2].detections == ()
    assert world.target_found.tolist() == [False, True, False]
    for m in msgs:  # what a receiver's strict decoder accepts
        assert decode_radar(encode(m)) == m
    truth = world_message(world, pos, np.zeros((3, 3)), 1_700_000_000.0)
    decoded = decode_world(encode(truth))
    assert len(decoded.vehicles) == 3 and len(decoded.obstacles) == 3
    assert [t.found for t in decoded.targets] == [False, True, False]


def test_radar_detection_probability_is_the_scenarios(make_scenario):
    sc = make_scenario(sensing={"obstacle_detection_prob": 0.6, "target_detection_prob": 0.3})
    world = ScenarioWorld(sc, np.random.default_rng(0))
    pos = world_to_ned_m(np.array([[3.0, 3.2, 1.5], [7.0, 12.0, 2.0]]), 10.0)
    rng = np.random.default_rng(9)
    seen = np.zeros(2)
    for _ in range(2000):
        msgs = scan(world, pos, np.array([True, True]), 0.0, rng)
        seen[0] += any(d.kind == "obstacle" for d in msgs[0].detections)
        seen[1] += any(d.kind == "target" for d in msgs[1].detections)
    np.testing.assert_allclose(seen / 2000, [0.6, 0.3], atol=0.04)


@pytest.mark.network
def test_radar_and_world_truth_over_zenoh():
    import zenoh

    from sitl_bridge.bus.session import SwarmFeed, zenoh_config

    sid = f"test-{uuid.uuid4().hex[:12]}"
    port = free_tcp_port()
    got: dict[str, list] = {"radar": [], "world": []}
    lock = threading.Lock()

    def on_sample(sample) -> None:
        key = str(sample.key_expr)
        with lock:
            got["world" if key.endswith("/world") else "radar"].append((key, bytes(sample.payload.to_bytes())))

    sub_conf = zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False)
    with zenoh.open(sub_conf) as session:
        subs = [session.declare_subscriber(f"swarmsearch/{sid}/uav/*/radar", on_sample),
                session.declare_subscriber(f"swarmsearch/{sid}/world", on_sample)]
        world = ScenarioWorld(PAPER, np.random.default_rng(0))
        feed = SwarmFeed(sid, config=zenoh_config(connect=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False))
        with feed:
            publisher = WorldPublisher(feed, world, np.random.default_rng(1), radar_hz=10.0, world_hz=10.0)
            config = ServerConfig(FleetConfig(PAPER, 2), speed=2.0, bind_host="127.0.0.1", bind_base_port=0,
                                  target_ports=(free_tcp_port(), free_tcp_port()))
            server = SitlServer(config, world=world, publisher=publisher)
            thread = threading.Thread(target=server.serve, daemon=True)
            thread.start()
            try:
                def both_radars_and_world() -> bool:
                    with lock:
                        return len({k for k, _ in got["radar"]}) == 2 and bool(got["world"])

                wait_until(both_radars_and_world, 15.0, "radar scans of both UAVs and a world message")
            finally:
                server.stop()
                thread.join(10)
                server.close()
        for s in subs:
            s.undeclare()
    assert {k for k, _ in got["radar"]} == {f"swarmsearch/{sid}/uav/0/radar", f"swarmsearch/{sid}/uav/1/radar"}
    for key, payload in got["radar"]:
        msg = decode_radar(payload, key=key)
        assert msg.stamp_s == pytest.approx(server.unix_start_s, abs=60.0)
    truth = decode_world(got["world"][-1][1])
    assert len(truth.vehicles) == 2 and len(truth.obstacles) == 3 and len(truth.targets) == 3
    home = server.fleet.starts_ned_m
    np.testing.assert_allclose([v.pos_ned_m for v in truth.vehicles], home, atol=1e-6)
    assert publisher.errors == 0
