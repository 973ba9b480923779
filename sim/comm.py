"""Limited radio (issue 12, scenario table ``[comm]``): what each UAV knows of its team.

Without ``[comm]`` the team shares one truth (the observation reads the world's visit grid,
its found targets and every peer's position). With it, each UAV keeps its own team map, and
team messages reach a peer only as a radio would carry them:

- At the end of every step each UAV that flew it (active at its start) broadcasts one message:
  its position after the step, whether it still flies (a UAV that crashed in the step sends
  its last message, flagged down), the cell it entered (one visit, as the world counts it)
  and the targets it knows found (its own finds and those it heard of: relayed).
- Peer u receives the message of p when, at sending, they are within ``comm.range`` world
  units (omitted: any distance) and the message is not lost (probability ``comm.drop_prob``,
  seeded); it arrives ``comm.delay_steps`` steps later. A UAV adds its own visits and finds at
  once.
- On arrival u adds the visit to its own map, the found targets to its own set, and takes
  p's position as p's. A peer is present in u's observation in a step when a message of it
  arrived in that step and said it still flies (a lost, late or out-of-range peer is absent).
  At a reset every UAV knows the starts of all (the plan), so the first observation sees every
  peer, as without ``[comm]``.

With ``range`` omitted, ``drop_prob = 0`` and ``delay_steps = 0`` every UAV's map is the world's
grid, its found set the team's and its peers the truth: the observation equals the one without
``[comm]`` bit for bit (tests/sim/test_comm.py). Known limit: a UAV that detects a target some
peer found first (unknown to it) learns of it only by message, as the world reports only
first finds per UAV (``StepEvents.newly_found``).

The reward and the metrics still use the world's truth (the team's grid n_p of eq. 11, the
team's finds): the radio limits what a UAV sees, not what the episode counts. The same numpy
code runs on both backends (after the step, before the observation), and both observations
read it (the compiled one through :mod:`sim.compiled.observe_kernel`).
"""

from __future__ import annotations

import numpy as np

from sim.scenario import Comm, Scenario
from sim.state import WorldState
from sim.visits import VisitViews
from sim.world import StepEvents


def within_range(comm: Comm, receiver_pos: np.ndarray, sender_pos: np.ndarray) -> np.ndarray | bool:
    """Whether a message sent from ``sender_pos`` reaches ``receiver_pos`` (both (..., 3) world
    units, broadcast against each other): distance <= ``comm.range`` (True when the range is
    omitted: any distance)."""
    if comm.range is None:
        return True
    gap = receiver_pos - sender_pos
    sq = gap * gap
    dist_sq = sq[..., 0] + sq[..., 1]
    dist_sq += sq[..., 2]
    return dist_sq <= comm.range * comm.range


def survives_loss(comm: Comm, uniforms: np.ndarray | float | None) -> np.ndarray | bool:
    """Whether a message survives ``comm.drop_prob``, given one uniform draw in [0, 1) per message
    (``uniforms``; None, only allowed without drops: no draw is made then)."""
    if comm.drop_prob <= 0.0:
        return True
    if uniforms is None:
        raise ValueError(f"comm.drop_prob = {comm.drop_prob:g} needs one uniform draw per message")
    return np.asarray(uniforms) >= comm.drop_prob


def message_reaches(comm: Comm, receiver_pos: np.ndarray, sender_pos: np.ndarray,
                    uniforms: np.ndarray | float | None = None) -> np.ndarray | bool:
    """The radio's rules for one message or a batch (:func:`within_range` and
    :func:`survives_loss`); the delay is the caller's (the env's slots, the agent's queue).
    The one place the simulator and the deployed agent (:mod:`sitl_bridge.agent.radio`) both
    decide whether a team message is heard."""
    return within_range(comm, receiver_pos, sender_pos) & survives_loss(comm, uniforms)


class TeamRadio:
    """The per-UAV team knowledge of E worlds of U UAVs under ``scenario.comm``.

    known_visits (E*U, gx, gy, gz) int32: UAV u of world e's visit map is grid e*U + u, with
    its views in ``views`` (:class:`sim.visits.VisitViews`); known_found (E,U,T) bool;
    peer_pos (E,U,U,3) world units: where u last heard p; peer_present (E,U,U) bool: a message of
    p that says it flies arrived this step (False on the diagonal)."""

    def __init__(self, scenario: Scenario, n_envs: int) -> None:
        assert scenario.comm is not None
        self.comm: Comm = scenario.comm
        E, U, T = n_envs, scenario.n_uav, scenario.n_targets
        self.n_envs, self.n_uav = E, U
        grid = scenario.space.grid_shape
        self._starts = np.asarray(scenario.uav.starts, float)
        self._cell_size, self._grid_max = scenario.space.cell_size, np.asarray(grid) - 1
        self._strides = np.array([grid[1] * grid[2], grid[2], 1])
        self.known_visits = np.zeros((E * U, *grid), np.int32)
        self.views = VisitViews(E * U, grid)
        self.known_found = np.zeros((E, U, T), bool)
        self.peer_pos = np.zeros((E, U, U, 3))
        self.peer_present = np.zeros((E, U, U), bool)
        slots = self.comm.delay_steps + 1  # messages in flight, by step modulo slots
        self._sent = np.zeros((slots, E, U, U), bool)  # [slot, e, receiver, sender] will arrive
        self._pos = np.zeros((slots, E, U, 3))
        self._flying = np.zeros((slots, E, U), bool)
        self._cell = np.zeros((slots, E, U), np.intp)
        self._visited = np.zeros((slots, E, U), bool)
        self._found = np.zeros((slots, E, U, T), bool)
        self._not_self = ~np.eye(U, dtype=bool)

    def reset(self, env_index: np.ndarray) -> None:
        """New episodes in ``env_index``: empty maps, nothing in flight, every peer at its start."""
        grids = (np.asarray(env_index)[:, None] * self.n_uav + np.arange(self.n_uav)).reshape(-1)
        self.known_visits[grids] = 0
        self.views.reset(grids)
        self.known_found[env_index] = False
        self.peer_pos[env_index] = self._starts[None, :, :]
        self.peer_present[env_index] = self._not_self
        self._sent[:, env_index] = False

    def after_step(self, state: WorldState, events: StepEvents, active_before: np.ndarray,
                   rng: np.random.Generator) -> None:
        """Send this step's messages and deliver those due (call after the world step, before any
        autoreset). active_before (E,U): the UAVs that flew the step. Random draws, when
        ``drop_prob`` > 0: (E, U, U) float64 uniforms, [e, receiver, sender]."""
        assert events.cell is not None
        E, U = self.n_envs, self.n_uav
        slot = state.step % len(self._sent)  # (E,) this step's slot, per world
        worlds = np.arange(E)
        pos = state.uav_pos
        reach = active_before[:, None, :] & self._not_self  # [e, u, p]: p sends, u is another UAV
        uniforms = rng.random((E, U, U)) if self.comm.drop_prob > 0.0 else None
        reach &= message_reaches(self.comm, pos[:, :, None, :], pos[:, None, :, :], uniforms)
        own_found = self.known_found | (events.newly_found & active_before[:, :, None])
        self._sent[slot, worlds] = reach
        self._pos[slot, worlds] = pos
        self._flying[slot, worlds] = state.uav_active
        self._cell[slot, worlds] = events.cell
        self._visited[slot, worlds] = active_before
        self._found[slot, worlds] = own_found
        self.known_found |= own_found
        due = (state.step - self.comm.delay_steps) % len(self._sent)
        arrived = self._sent[due, worlds] & (state.step >= self.comm.delay_steps + 1)[:, None, None]
        self._sent[due, worlds] = False
        self._deliver(due, arrived, events.cell, active_before)

    def _deliver(self, due: np.ndarray, arrived: np.ndarray, own_cell: np.ndarray, own_visit: np.ndarray) -> None:
        """Own visits and the arrived messages ([e, u, p] bool) into every UAV's knowledge."""
        E, U = self.n_envs, self.n_uav
        worlds = np.arange(E)
        sender_pos, flying = self._pos[due, worlds], self._flying[due, worlds]  # (E,P,3), (E,P)
        np.copyto(self.peer_pos, sender_pos[:, None], where=arrived[..., None])
        self.peer_present[...] = arrived & flying[:, None, :]
        self.known_found |= np.logical_or.reduce(arrived[..., None] & self._found[due, worlds][:, None], axis=2)
        # Visit updates of each map: its own (slot p == u) and the peers' that arrived, U per map.
        cells = np.broadcast_to(self._cell[due, worlds][:, None, :], (E, U, U)).copy()
        visited = arrived & self._visited[due, worlds][:, None, :]
        diagonal = np.arange(U)
        cells[:, diagonal, diagonal] = own_cell
        visited[:, diagonal, diagonal] = own_visit
        grids = cells.reshape(E * U, U)
        updates = visited.reshape(E * U, U)
        flat = self.known_visits.reshape(E * U, -1)
        first = updates & (flat[np.arange(E * U)[:, None], grids] == 0)
        np.add.at(flat, (np.broadcast_to(np.arange(E * U)[:, None], grids.shape)[updates], grids[updates]), 1)
        self.views.entered(self.known_visits, grids, first)

    def unvisited_fractions(self, dir_matrix: np.ndarray) -> np.ndarray:
        """(E*U, 2S) float32: each map's unvisited slabs times ``dir_matrix`` (:mod:`sim.observation`),
        one UAV at a time, (E, S) rows per product as the shared map's (BLAS rounds by the
        shape of the product, so perfect comms give the shared map's bits)."""
        E, U = self.n_envs, self.n_uav
        slabs = self.views.slabs.reshape(E, U, -1)
        fractions = np.empty((E, U, dir_matrix.shape[1]), np.float32)
        for u in range(U):
            fractions[:, u] = np.ascontiguousarray(slabs[:, u]) @ dir_matrix
        return fractions.reshape(E * U, -1)

    def observation_parts(self, peer_index: np.ndarray, dir_matrix: np.ndarray) -> dict[str, np.ndarray]:
        """The team parts of the observation rows u*E + e (B = U*E): visits (E*U grids),
        grid_index (B,), found_fraction (B,), peer_pos (B,P,3), peer_valid (B,P), P = U - 1 in
        ``peer_index`` (U,P) order, and the maps' views (:meth:`unvisited_fractions` too)."""
        E, U = self.n_envs, self.n_uav
        fractions = self.unvisited_fractions(dir_matrix)
        rows_u, rows_e = np.repeat(np.arange(U), E), np.tile(np.arange(E), U)
        found = np.add.reduce(self.known_found, axis=2) / max(self.known_found.shape[2], 1)
        peers = peer_index[rows_u]  # (B,P)
        return {"visits": self.known_visits, "grid_index": rows_e * U + rows_u,
                "found_fraction": found[rows_e, rows_u],
                "peer_pos": self.peer_pos[rows_e[:, None], rows_u[:, None], peers],
                "peer_valid": self.peer_present[rows_e[:, None], rows_u[:, None], peers],
                "visit_code": self.views.code, "unvisited_slabs": self.views.slabs,
                "unvisited_blocks": self.views.blocks, "unvisited_fractions": fractions}


def comm_warnings(scenario: Scenario) -> list[str]:
    """Warnings (valid but likely unintended): a comm model under which a UAV hears nobody
    from step 0 (``drop_prob = 1``, or a range shorter than the distance from its start to
    every other start)."""
    comm = scenario.comm
    if comm is None or scenario.n_uav < 2:
        return []
    if comm.drop_prob >= 1.0:
        return [f"{scenario.source}: comm.drop_prob = 1: every team message is lost, every UAV is deaf from step 0"]
    if comm.range is None:
        return []
    starts = np.asarray(scenario.uav.starts)
    dist = np.linalg.norm(starts[:, None] - starts[None], axis=2) + np.diag(np.full(len(starts), np.inf))
    deaf = np.flatnonzero(dist.min(axis=1) > comm.range)
    return [f"{scenario.source}: comm.range = {comm.range:g} is shorter than the distance from UAV {u}'s start to "
            f"every other start: it is deaf from step 0" for u in deaf]
