"""The deployed agent's reflexes and the autopilot server's collisions decide as the world the
policy was trained in does (:func:`sim.world.step_world`, the reference), on the same
geometries: hand-made ones at the rules' edges and seeded random ones.

- obstacle reflex: reversed or not, escaped or not, and the velocity flown (direction and
  length: the escape flies the commanded step length, as the world's);
- peer reflex: reversed or not;
- collisions: inside or on an obstacle's surface, within ``separation`` (<=) of another UAV.

The world runs one step of E worlds at once; UAV 0 is the one decided for (its peers, when a
geometry has one, are UAV 1; the other UAVs are crashed, so nothing sees them). World
obstacles are static at the place the agent predicts them to (its tracked obstacle is
``horizon_s`` earlier on its velocity), which is the world's order: obstacles move first.
Peer separation (the agent's own rule 3) is off here: the world has no such rule.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest

from sim.geo import world_to_ned_m
from sim.layout import reset_worlds
from sim.motion_codes import MOTION_CODES
from sim.scenario import Scenario
from sim.state import allocate_state
from sim.world import step_world
from sitl_bridge.agent.decision import safety_config_for
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate, apply_safety
from sitl_bridge.sitl.fleet import obstacle_contacts, separation_contacts
from tests.conftest import scenario_with

SCENARIO = scenario_with("paper", uav={"separation": 0.5})  # 0.5: an exact binary fraction, for edge cases
MPU, STEP_S = SCENARIO.space.meters_per_unit, SCENARIO.space.step_s
SPEED = SCENARIO.uav.speed  # world units per step
FAR = np.array([[1.0, 1.0, 1.0], [13.0, 1.0, 1.0], [1.0, 13.0, 1.0]])  # obstacles out of everyone's way
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


@dataclass
class Geometry:
    """One decision for UAV 0 (world units, world frame): where it is and the step it asks for,
    the obstacles (centres after this step's move, radii), their velocity as the agent's
    tracker reports it (world units per step), and an optional peer with its step."""

    uav: np.ndarray
    step: np.ndarray
    centres: np.ndarray = field(default_factory=FAR.copy)
    radii: np.ndarray = field(default_factory=lambda: np.full(3, 0.3))
    obstacle_steps: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    peer: np.ndarray | None = None
    peer_step: np.ndarray = field(default_factory=lambda: np.zeros(3))


def _world_decisions(scenario: Scenario, geometries: list[Geometry]) -> tuple[np.ndarray, np.ndarray]:
    """(reflex (E,) bool, displacement (E, 3) world units) of UAV 0 in each geometry."""
    n = len(geometries)
    state = allocate_state(scenario, n)
    reset_worlds(scenario, state, np.arange(n), np.random.default_rng(0))
    state.obstacle_motion[:] = MOTION_CODES["static"]
    state.target_motion[:] = MOTION_CODES["static"]
    state.target_pos[:] = [12.5, 12.5, 2.5]
    disp = np.zeros((n, scenario.n_uav, 3))
    for e, g in enumerate(geometries):
        state.obstacle_pos[e] = g.centres
        state.obstacle_radius[e] = g.radii
        state.uav_active[e] = False
        state.uav_active[e, 0] = True
        state.uav_pos[e, 0] = g.uav
        disp[e, 0] = g.step
        if g.peer is not None:
            state.uav_active[e, 1] = True
            state.uav_pos[e, 1] = g.peer
            disp[e, 1] = g.peer_step
    events = step_world(scenario, state, disp, np.random.default_rng(0))
    return events.reflex[:, 0], events.displacement[:, 0]


def _agent_decision(scenario: Scenario, g: Geometry) -> tuple[bool, np.ndarray, list[str]]:
    """(reflex fired, displacement in world units per step, rules fired) of the agent's safety layer."""
    cfg = dataclasses.replace(safety_config_for(scenario), separation_m=0.0)
    per_step_to_m_s = MPU / STEP_S
    obstacles = [ObstacleEstimate(world_to_ned_m(c - s, MPU), world_to_ned_m(s, MPU) / STEP_S, float(r * MPU))
                 for c, r, s in zip(g.centres, g.radii, g.obstacle_steps, strict=True)]
    peers = [] if g.peer is None else [PeerEstimate(world_to_ned_m(g.peer, MPU),
                                                    world_to_ned_m(g.peer_step, MPU) / STEP_S)]
    result = apply_safety(world_to_ned_m(g.uav, MPU), world_to_ned_m(g.step, MPU) / STEP_S, obstacles, peers, cfg)
    world_step = result.vel_ned_m_s / per_step_to_m_s
    step = np.array([world_step[1], world_step[0], -world_step[2]])  # NED -> world (x east, y north, z up)
    reflex = "obstacle_reflex" in result.fired or "peer_reflex" in result.fired
    return reflex, step, result.fired


def _assert_same_decisions(geometries: list[Geometry]) -> list[list[str]]:
    world_reflex, world_disp = _world_decisions(SCENARIO, geometries)
    fired = []
    for e, g in enumerate(geometries):
        reflex, disp, rules = _agent_decision(SCENARIO, g)
        assert reflex == bool(world_reflex[e]), (e, g, rules)
        np.testing.assert_allclose(disp, world_disp[e], atol=1e-9, err_msg=f"geometry {e}: {g} ({rules})")
        fired.append(rules)
    return fired


def test_hand_made_edges_of_the_reflex_and_the_escape() -> None:
    uav = np.array([5.0, 5.0, 1.5])
    cases = {
        "free": Geometry(uav, np.array([0.0, SPEED, 0.0])),
        # surface 0.1 ahead of the proposed position (within d_s = 0.2): reversed
        "reverse": Geometry(uav, np.array([0.0, SPEED, 0.0]), centres=np.array([[5.0, 5.8, 1.5], *FAR[1:]]),
                            radii=np.array([0.5, 0.3, 0.3])),
        # beside the UAV: +x and -x both end within d_s; escape straight away (-y), at the step length
        "escape": Geometry(uav, np.array([SPEED, 0.0, 0.0]), centres=np.array([[5.0, 5.45, 1.5], *FAR[1:]])),
        # the obstacle's centre is where the UAV is: escape straight up
        "on the centre": Geometry(uav, np.array([SPEED, 0.0, 0.0]), centres=np.array([uav, *FAR[1:]]),
                                  radii=np.array([0.5, 0.3, 0.3])),
        # moving obstacle: the agent predicts it onto the UAV's path (the world has it there already)
        "predicted": Geometry(uav, np.array([0.0, SPEED, 0.0]), centres=np.array([[5.0, 5.8, 1.5], *FAR[1:]]),
                              radii=np.array([0.5, 0.3, 0.3]),
                              obstacle_steps=np.array([[0.3, 0.1, 0.0], [0, 0, 0], [0, 0, 0]])),
        # a hovering UAV is never reversed, even next to an obstacle
        "hover": Geometry(uav, np.zeros(3), centres=np.array([[5.0, 5.45, 1.5], *FAR[1:]])),
        # a peer whose next position is 0.5 ahead: within separation + d_s = 0.7 and closer: reversed
        "peer ahead": Geometry(uav, np.array([0.0, SPEED, 0.0]), peer=np.array([5.0, 5.7, 1.5])),
        # the same peer behind a UAV moving away from it: not closer, not reversed
        "peer behind": Geometry(uav, np.array([0.0, -SPEED, 0.0]), peer=np.array([5.0, 5.4, 1.5])),
        # a peer 0.6 ahead would be reversed from, but it moves out of the way: its next position counts
        "peer leaving": Geometry(uav, np.array([0.0, SPEED, 0.0]), peer=np.array([5.0, 5.8, 1.5]),
                                 peer_step=np.array([0.0, SPEED, 0.0])),
        "peer staying": Geometry(uav, np.array([0.0, SPEED, 0.0]), peer=np.array([5.0, 5.8, 1.5])),
        # an obstacle reflex is not undone by the peer reflex
        "both": Geometry(uav, np.array([0.0, SPEED, 0.0]), centres=np.array([[5.0, 5.8, 1.5], *FAR[1:]]),
                         radii=np.array([0.5, 0.3, 0.3]), peer=np.array([5.0, 4.6, 1.5])),
    }
    fired = dict(zip(cases, _assert_same_decisions(list(cases.values())), strict=True))
    assert fired["free"] == [] and fired["hover"] == []
    assert fired["reverse"] == ["obstacle_reflex"] and fired["predicted"] == ["obstacle_reflex"]
    assert fired["escape"] == ["obstacle_reflex", "obstacle_escape"] == fired["on the centre"]
    assert fired["peer ahead"] == fired["peer staying"] == ["peer_reflex"]
    assert fired["peer behind"] == fired["peer leaving"] == []
    assert fired["both"] == ["obstacle_reflex"]


def test_the_escape_flies_the_commanded_step_length_not_the_speed_limit() -> None:
    """A slow command (half a step) near an obstacle on both sides escapes at its own speed,
    as the world does (its escape is as long as the displacement)."""
    g = Geometry(np.array([5.0, 5.0, 1.5]), np.array([SPEED / 2, 0.0, 0.0]),
                 centres=np.array([[5.0, 5.35, 1.5], *FAR[1:]]))
    (fired,) = _assert_same_decisions([g])
    assert "obstacle_escape" in fired


def _random_geometry(rng: np.random.Generator) -> Geometry:
    uav = rng.uniform([1.5, 1.5, 0.8], [12.5, 12.5, 2.2])
    step = AXES[rng.integers(len(AXES))] * SPEED * rng.choice([1.0, 1.0, 0.5])
    if rng.random() < 0.3:  # a peer close by, obstacles out of the way
        peer = uav + rng.normal(size=3) / 3.0
        peer_step = AXES[rng.integers(len(AXES))] * SPEED * rng.integers(0, 2)
        return Geometry(uav, step, peer=peer, peer_step=peer_step)
    radii = rng.uniform(0.2, 0.6, 3)
    direction = rng.normal(size=(3, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    centres = uav + direction * (radii + rng.uniform(0.02, 0.7, 3))[:, None]
    obstacle_steps = rng.normal(scale=0.05, size=(3, 3))
    return Geometry(uav, step, centres=centres, radii=radii, obstacle_steps=obstacle_steps)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_seeded_random_geometries_decide_alike(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geometries = [_random_geometry(rng) for _ in range(300)]
    fired = _assert_same_decisions(geometries)
    counts = {rule: sum(rule in f for f in fired) for rule in ("obstacle_reflex", "obstacle_escape", "peer_reflex")}
    assert all(n >= 5 for n in counts.values()), counts  # every rule was exercised, not only "no reflex"
    assert sum(not f for f in fired) >= 30  # and free moves too


def _world_collided(scenario: Scenario, uav_pos: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(U,) bool: the world's collision test on UAVs hovering at ``uav_pos`` (U, 3) world units."""
    state = allocate_state(scenario, 1)
    reset_worlds(scenario, state, np.array([0]), np.random.default_rng(0))
    state.obstacle_motion[:] = MOTION_CODES["static"]
    state.target_motion[:] = MOTION_CODES["static"]
    state.obstacle_pos[0], state.obstacle_radius[0], state.uav_pos[0] = centres, radii, uav_pos
    state.uav_active[0] = True
    return step_world(scenario, state, np.zeros((1, scenario.n_uav, 3)), np.random.default_rng(0)).collided[0]


def _server_collided(uav_pos: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    pos_m = world_to_ned_m(uav_pos, MPU)
    hit = obstacle_contacts(pos_m, world_to_ned_m(centres, MPU), radii * MPU).any(axis=1)
    return hit | separation_contacts(pos_m, SCENARIO.uav.separation * MPU).any(axis=1)


def test_collisions_on_the_edges_and_in_seeded_random_geometries() -> None:
    # UAV 0 exactly on an obstacle's surface, UAVs 1 and 2 exactly `separation` apart, UAV 3 clear
    centres, radii = np.array([[5.0, 5.0, 1.5], *FAR[1:]]), np.array([0.5, 0.25, 0.25])
    edge = np.array([[5.5, 5.0, 1.5], [8.0, 8.0, 1.5], [8.5, 8.0, 1.5], [10.0, 5.0, 1.5]])
    world = _world_collided(SCENARIO, edge, centres, radii)
    assert world.tolist() == [True, True, True, False]
    assert _server_collided(edge, centres, radii).tolist() == world.tolist()
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(100):
        centres = rng.uniform([1, 1, 0.5], [13, 13, 2.5], (3, 3))
        radii = rng.uniform(0.2, 0.6, 3)
        uavs = centres[rng.integers(3)] + rng.normal(scale=0.5, size=(SCENARIO.n_uav, 3))
        world = _world_collided(SCENARIO, uavs, centres, radii)
        assert _server_collided(uavs, centres, radii).tolist() == world.tolist()
        hits += int(world.sum())
    assert hits >= 50
