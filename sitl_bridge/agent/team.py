"""Team knowledge of one agent: found targets, the shared visit grid and peers' last state.

Pure (no zenoh, no clock): every method that depends on time takes ``now_s`` or ``heard_s``
on the caller's clock. Frames: positions and velocities are local NED metres / m/s, as on
the wire (:mod:`sitl_bridge.bus.messages`); the visit grid is the scenario's world grid
(``space.grid_shape`` cells of edge ``space.cell_size`` world units, indexed x east, y north,
z up), with positions mapped to cells exactly as the simulator does
(:func:`sim.world.cell_index`, clipped into the grid).

- Visits: the agent calls :meth:`TeamKnowledge.record_own_position` once per decision step,
  as the simulator adds one visit per UAV per step; peers' ``explored`` deltas are added on
  receipt. :meth:`take_new_cells` hands out (and clears) the own visits not yet published.
- Found targets: a union, deduplicated: two reports are one target when both carry the same
  id, or when neither id settles it and they lie within ``target_merge_m`` of each other.
  (Moving targets found far apart without ids would count twice: give ids when targets move.)
- Peers: the last accepted team message of each peer, when we heard it and whether its
  liveliness token is there. A peer is *stale* when not heard within ``stale_after_s`` or
  when its liveliness token went away. Messages are accepted in sequence order per peer; a
  lower ``seq`` with a later ``stamp_s`` is taken as a restarted peer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geo import ned_m_to_world
from sim.scenario import Scenario
from sim.world import cell_index
from sitl_bridge.bus.messages import SensorId, TargetReport, TeamMessage

Cell = tuple[int, int, int]


@dataclass(frozen=True)
class FoundTarget:
    """A target the team found: pos_ned_m (3,) where it was found, by whom and when."""

    pos_ned_m: tuple[float, float, float]
    found_by: int
    found_s: float
    id: SensorId = None


@dataclass(frozen=True)
class PeerState:
    """A peer's last accepted state. pos_ned_m / vel_ned_m_s as sent (extrapolated by
    :meth:`TeamKnowledge.peers` to ``now_s``); heard_s on the receiver's clock."""

    uav: int
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    status: str
    mission_complete: bool
    seq: int
    stamp_s: float
    heard_s: float
    alive: bool
    stale: bool


@dataclass(frozen=True)
class HeardPeers:
    """What the merged team messages say of the live peers, for a policy that keeps its own map
    (:mod:`sitl_bridge.agent.baseline_policy`). pos_ned_m / vel_ned_m_s: each live, non-stale
    peer's last accepted message, as sent (not extrapolated); swept: the peers with a message
    merged since the last :meth:`TeamKnowledge.take_heard` (each message is one radar sweep at
    the position it names: the sender's radar found nothing there beyond the targets it reports)."""

    pos_ned_m: dict[int, np.ndarray]
    vel_ned_m_s: dict[int, np.ndarray]
    swept: frozenset[int]


@dataclass(frozen=True)
class MergeResult:
    """What merging one team message did; ``reason`` says why it was refused."""

    accepted: bool
    reason: str = ""
    new_targets: int = 0
    cells: int = 0


class TeamKnowledge:
    """What UAV ``own_uav`` knows of its team. Not thread-safe: feed it from one thread."""

    def __init__(self, scenario: Scenario, own_uav: int, stale_after_s: float = 1.5,
                 target_merge_m: float | None = None) -> None:
        if stale_after_s <= 0:
            raise ValueError(f"stale_after_s must be > 0, got {stale_after_s}")
        self.scenario = scenario
        self.own_uav = own_uav
        self.stale_after_s = stale_after_s
        mpu = scenario.space.meters_per_unit
        self.target_merge_m = target_merge_m if target_merge_m is not None else scenario.space.cell_size * mpu
        self._grid_shape = scenario.space.grid_shape
        self._visits = np.zeros(self._grid_shape, np.int64)
        self._pending: dict[Cell, int] = {}
        self._targets: list[FoundTarget] = []
        self._peers: dict[int, PeerState] = {}
        self._lost: set[int] = set()
        self._merged_since: set[int] = set()

    # ------------------------------------------------------------------ visits

    @property
    def visits(self) -> np.ndarray:
        """(gx, gy, gz) team visit counts (own and peers'); read-only view."""
        view = self._visits.view()
        view.flags.writeable = False
        return view

    def cell_of(self, pos_ned_m: np.ndarray | tuple[float, float, float]) -> Cell:
        """Visit-grid cell of a local NED position (clipped into the grid)."""
        world = ned_m_to_world(pos_ned_m, self.scenario.space.meters_per_unit)
        ix, iy, iz = cell_index(world, self.scenario.space.cell_size, self._grid_shape)
        return int(ix), int(iy), int(iz)

    def record_own_position(self, pos_ned_m: np.ndarray | tuple[float, float, float]) -> Cell:
        """One visit of the own UAV at ``pos_ned_m`` (call once per decision step)."""
        cell = self.cell_of(pos_ned_m)
        self._visits[cell] += 1
        self._pending[cell] = self._pending.get(cell, 0) + 1
        return cell

    def take_new_cells(self) -> tuple[tuple[int, int, int, int], ...]:
        """Own visits since the last call, as (ix, iy, iz, count), and forget them."""
        out = tuple((c[0], c[1], c[2], n) for c, n in sorted(self._pending.items()))
        self._pending.clear()
        return out

    def _add_peer_cells(self, explored: tuple[tuple[int, int, int, int], ...]) -> int:
        gx, gy, gz = self._grid_shape
        added = 0
        for ix, iy, iz, count in explored:
            if 0 <= ix < gx and 0 <= iy < gy and 0 <= iz < gz and count > 0:
                self._visits[ix, iy, iz] += count
                added += 1
        return added

    # ------------------------------------------------------------------ targets

    @property
    def found_targets(self) -> tuple[FoundTarget, ...]:
        return tuple(self._targets)

    def add_found_target(self, pos_ned_m: tuple[float, float, float] | np.ndarray, found_s: float,
                         found_by: int | None = None, target_id: SensorId = None) -> bool:
        """Record a found target; False if it is one the team already knew."""
        pos = tuple(float(v) for v in np.asarray(pos_ned_m, dtype=float).reshape(3))
        for known in self._targets:
            if target_id is not None and known.id is not None:
                if known.id == target_id:
                    return False
                continue
            if float(np.linalg.norm(np.subtract(known.pos_ned_m, pos))) <= self.target_merge_m:
                return False
        self._targets.append(FoundTarget(pos_ned_m=pos, found_by=self.own_uav if found_by is None else found_by,  # type: ignore[arg-type]
                                         found_s=found_s, id=target_id))
        return True

    def all_found(self, n_targets: int | None = None) -> bool:
        """True once the team knows ``n_targets`` targets (default: the scenario's count)."""
        n = self.scenario.n_targets if n_targets is None else n_targets
        return len(self._targets) >= n

    def target_reports(self) -> tuple[TargetReport, ...]:
        """All targets the team knows, for the own team message (the union travels each time,
        so a lost message loses nothing)."""
        return tuple(TargetReport(pos_ned_m=t.pos_ned_m, id=t.id) for t in self._targets)

    # ------------------------------------------------------------------ peers

    def merge(self, msg: TeamMessage, heard_s: float) -> MergeResult:
        """Merge a peer's (already validated) team message heard at ``heard_s``."""
        if msg.uav == self.own_uav:
            return MergeResult(False, "own")
        prev = self._peers.get(msg.uav)
        if prev is not None and msg.seq <= prev.seq and msg.stamp_s <= prev.stamp_s:
            return MergeResult(False, "duplicate" if msg.seq == prev.seq else "out_of_order")
        self._peers[msg.uav] = PeerState(
            uav=msg.uav, pos_ned_m=np.array(msg.pos_ned_m, dtype=float),
            vel_ned_m_s=np.array(msg.vel_ned_m_s, dtype=float), status=msg.status,
            mission_complete=msg.mission_complete, seq=msg.seq, stamp_s=msg.stamp_s, heard_s=heard_s,
            alive=msg.uav not in self._lost, stale=False)
        self._merged_since.add(msg.uav)
        new_targets = sum(self.add_found_target(t.pos_ned_m, msg.stamp_s, msg.uav, t.id) for t in msg.targets_found)
        cells = self._add_peer_cells(msg.explored)
        return MergeResult(True, new_targets=new_targets, cells=cells)

    def peer_alive(self, uav: int, alive: bool) -> None:
        """Liveliness of a peer's token changed (appeared: True, gone: False)."""
        if alive:
            self._lost.discard(uav)
        else:
            self._lost.add(uav)

    def peers(self, now_s: float, include_stale: bool = False) -> list[PeerState]:
        """Peers' states at ``now_s``: positions extrapolated along their velocity from their
        stamp (at most ``stale_after_s`` ahead), with ``stale`` set; by index order."""
        out = []
        for uav in sorted(self._peers):
            p = self._peers[uav]
            alive = uav not in self._lost
            stale = (not alive) or (now_s - p.heard_s > self.stale_after_s)
            if stale and not include_stale:
                continue
            ahead_s = float(np.clip(now_s - p.stamp_s, 0.0, self.stale_after_s))
            out.append(PeerState(uav=uav, pos_ned_m=p.pos_ned_m + p.vel_ned_m_s * ahead_s,
                                 vel_ned_m_s=p.vel_ned_m_s.copy(), status=p.status,
                                 mission_complete=p.mission_complete, seq=p.seq, stamp_s=p.stamp_s,
                                 heard_s=p.heard_s, alive=alive, stale=stale))
        return out

    def take_heard(self, now_s: float) -> HeardPeers:
        """The live peers' last messages as sent and who was heard since the last call (see
        :class:`HeardPeers`); forgets the latter. A stale peer is left out of both."""
        live = {p.uav for p in self.peers(now_s)}
        heard = HeardPeers(pos_ned_m={u: self._peers[u].pos_ned_m.copy() for u in sorted(live)},
                           vel_ned_m_s={u: self._peers[u].vel_ned_m_s.copy() for u in sorted(live)},
                           swept=frozenset(self._merged_since & live))
        self._merged_since.clear()
        return heard

    def stale_peers(self, now_s: float) -> list[int]:
        """Indices of peers heard from once that are now stale."""
        return [p.uav for p in self.peers(now_s, include_stale=True) if p.stale]

    def peers_done(self, now_s: float) -> list[int]:
        """Live peers that say the mission is complete."""
        return [p.uav for p in self.peers(now_s) if p.mission_complete]

    # ------------------------------------------------------------------ own message

    def team_message(self, seq: int, stamp_s: float, pos_ned_m: tuple[float, float, float] | np.ndarray,
                     vel_ned_m_s: tuple[float, float, float] | np.ndarray, status: str,
                     mission_complete: bool | None = None) -> TeamMessage:
        """The own team message: state, every known target and the own visits since the last
        message (taken: call once per publication). mission_complete defaults to
        :meth:`all_found`."""
        return TeamMessage(
            uav=self.own_uav, seq=seq, stamp_s=stamp_s,
            pos_ned_m=tuple(float(v) for v in np.asarray(pos_ned_m, dtype=float).reshape(3)),  # type: ignore[arg-type]
            vel_ned_m_s=tuple(float(v) for v in np.asarray(vel_ned_m_s, dtype=float).reshape(3)),  # type: ignore[arg-type]
            status=status, mission_complete=self.all_found() if mission_complete is None else mission_complete,
            targets_found=self.target_reports(), explored=self.take_new_cells())
