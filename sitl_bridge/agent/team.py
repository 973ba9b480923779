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
- Full maps (resynchronisation): a delta that never arrives (a partition, a lost message)
  would be missing for good, so now and then the own team message also carries the whole team
  map as a bitset (``explored_map``, :class:`sitl_bridge.bus.visit_map.VisitMap`: which cells
  are explored, own visits and heard ones, so it relays): once after hearing a peer anew (its
  liveliness token appearing for the first time or again after it went away, its first
  message, its first message after ``stale_after_s`` of silence, or a restarted peer), and every
  ``map_digest_steps`` own messages (one per decision step; 0: only on those events). A
  received map marks each cell it holds explored that this grid has at 0 visits as visited
  once (counts do not travel in a map, so a repeated map changes nothing); a map of another
  grid shape refuses the whole message (``map_shape``). A map is just another team message:
  the agent's radio model (:mod:`sitl_bridge.agent.radio`, ``--comm-model scenario``) carries
  or loses it by the same range and drop rules, and a lost one is repaired by a later digest.
- Found targets: a union, deduplicated: two reports are one target when both carry the same
  id, or when neither id settles it and they lie within ``target_merge_m`` of each other.
  (Moving targets found far apart without ids would count twice: give ids when targets move.)
- Peers: the last accepted team message of each peer, when we heard it and whether its
  liveliness token is there. A peer is *stale* when not heard within ``stale_after_s`` or
  when its liveliness token went away. Messages are accepted in sequence order per peer; a
  lower ``seq`` with a later ``stamp_s`` is taken as a restarted peer.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from sim.geo import ned_m_to_world
from sim.scenario import Scenario
from sim.world import cell_index
from sitl_bridge.agent.config import DEFAULT_MAP_DIGEST_STEPS
from sitl_bridge.bus.messages import DEFAULT_LIMITS, SensorId, TargetReport, TeamMessage
from sitl_bridge.bus.visit_map import VisitMap

log = logging.getLogger(__name__)

Cell = tuple[int, int, int]
__all__ = ["DEFAULT_MAP_DIGEST_STEPS", "FoundTarget", "HeardPeers", "MergeResult", "PeerState", "TeamKnowledge",
           "visit_cell"]
#: Why an own message carries the full map (:attr:`TeamKnowledge.maps_sent` counts them).
MAP_NEW_PEER, MAP_PEER_BACK, MAP_PEER_RESTARTED, MAP_DIGEST = "new_peer", "peer_back", "peer_restarted", "digest"


def visit_cell(scenario: Scenario, pos_ned_m: np.ndarray | tuple[float, float, float] | list[float]) -> Cell:
    """The scenario's visit-grid cell (ix, iy, iz) of a local NED position in metres, as the
    simulator indexes it (:func:`sim.world.cell_index`, clipped into the grid)."""
    world = ned_m_to_world(np.asarray(pos_ned_m, float), scenario.space.meters_per_unit)
    ix, iy, iz = cell_index(world, scenario.space.cell_size, scenario.space.grid_shape)
    return int(ix), int(iy), int(iz)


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
    #: the message carried a full map; map_cells: cells it made explored here (0: nothing new)
    had_map: bool = False
    map_cells: int = 0


class TeamKnowledge:
    """What UAV ``own_uav`` knows of its team. Not thread-safe: feed it from one thread."""

    def __init__(self, scenario: Scenario, own_uav: int, stale_after_s: float = 1.5,
                 target_merge_m: float | None = None, map_digest_steps: int = DEFAULT_MAP_DIGEST_STEPS) -> None:
        if stale_after_s <= 0:
            raise ValueError(f"stale_after_s must be > 0, got {stale_after_s}")
        if isinstance(map_digest_steps, bool) or not isinstance(map_digest_steps, int) or map_digest_steps < 0:
            raise ValueError(f"map_digest_steps must be an integer >= 0, got {map_digest_steps!r}")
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
        self.map_digest_steps = map_digest_steps
        #: full maps are off for a grid a receiver's limits would refuse (the module docstring)
        self.maps_enabled = math.prod(self._grid_shape) <= DEFAULT_LIMITS.max_map_cells
        if not self.maps_enabled:
            log.warning("visit grid %s has more than %d cells: team messages carry no full maps",
                        self._grid_shape, DEFAULT_LIMITS.max_map_cells)
        self._map_due: str | None = None
        self._since_map = 0
        #: own full maps sent, by reason; maps merged from peers and the cells they made explored
        self.maps_sent: Counter[str] = Counter()
        self.last_map_reason: str | None = None
        self.maps_merged = 0
        self.map_cells_learned = 0

    # ------------------------------------------------------------------ visits

    @property
    def visits(self) -> np.ndarray:
        """(gx, gy, gz) team visit counts (own and peers'); read-only view."""
        view = self._visits.view()
        view.flags.writeable = False
        return view

    def cell_of(self, pos_ned_m: np.ndarray | tuple[float, float, float]) -> Cell:
        """Visit-grid cell of a local NED position (clipped into the grid)."""
        return visit_cell(self.scenario, pos_ned_m)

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

    @property
    def explored_cells(self) -> int:
        """Cells of the team map visited at least once."""
        return int(np.count_nonzero(self._visits))

    def explored_map(self) -> VisitMap:
        """The team map as a bitset: every cell visited at least once (own visits and peers')."""
        return VisitMap.from_explored(self._visits)

    def _merge_map(self, peer_map: VisitMap) -> int:
        """Mark the cells ``peer_map`` holds explored and this grid has at 0 as visited once."""
        new = peer_map.explored() & (self._visits == 0)
        self._visits[new] = 1
        return int(np.count_nonzero(new))

    def request_map(self, reason: str) -> None:
        """Send the full map with the next own message (the module docstring)."""
        if self._map_due is None:
            self._map_due = reason

    def _take_map(self) -> VisitMap | None:
        """The full map for the own message being built, if one is due; counts it."""
        self._since_map += 1
        reason = self._map_due
        if reason is None and self.map_digest_steps and self._since_map >= self.map_digest_steps:
            reason = MAP_DIGEST
        self.last_map_reason = reason if self.maps_enabled else None
        if self.last_map_reason is None:
            return None
        self._map_due, self._since_map = None, 0
        self.maps_sent[self.last_map_reason] += 1
        return self.explored_map()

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
        if msg.explored_map is not None and msg.explored_map.shape != self._grid_shape:
            return MergeResult(False, "map_shape")  # another scenario's grid: nothing of it is ours
        if prev is None:
            self.request_map(MAP_NEW_PEER)
        elif msg.seq < prev.seq:
            self.request_map(MAP_PEER_RESTARTED)
        elif heard_s - prev.heard_s > self.stale_after_s:
            self.request_map(MAP_PEER_BACK)
        self._peers[msg.uav] = PeerState(
            uav=msg.uav, pos_ned_m=np.array(msg.pos_ned_m, dtype=float),
            vel_ned_m_s=np.array(msg.vel_ned_m_s, dtype=float), status=msg.status,
            mission_complete=msg.mission_complete, seq=msg.seq, stamp_s=msg.stamp_s, heard_s=heard_s,
            alive=msg.uav not in self._lost, stale=False)
        self._merged_since.add(msg.uav)
        new_targets = sum(self.add_found_target(t.pos_ned_m, msg.stamp_s, msg.uav, t.id) for t in msg.targets_found)
        cells = self._add_peer_cells(msg.explored)
        map_cells = 0
        if msg.explored_map is not None:
            map_cells = self._merge_map(msg.explored_map)
            self.maps_merged += 1
            self.map_cells_learned += map_cells
        return MergeResult(True, new_targets=new_targets, cells=cells, had_map=msg.explored_map is not None,
                           map_cells=map_cells)

    def peer_alive(self, uav: int, alive: bool) -> None:
        """Liveliness of a peer's token changed (appeared: True, gone: False); a token that
        appears for the first time or again asks for the full map in the next own message."""
        if alive:
            if uav in self._lost:
                self.request_map(MAP_PEER_BACK)
            elif uav not in self._peers:
                self.request_map(MAP_NEW_PEER)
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
            stale = self._is_stale(p, now_s)
            if stale and not include_stale:
                continue
            ahead_s = min(max(now_s - p.stamp_s, 0.0), self.stale_after_s)  # floats: runs per peer and step
            out.append(PeerState(uav=uav, pos_ned_m=p.pos_ned_m + p.vel_ned_m_s * ahead_s,
                                 vel_ned_m_s=p.vel_ned_m_s.copy(), status=p.status,
                                 mission_complete=p.mission_complete, seq=p.seq, stamp_s=p.stamp_s,
                                 heard_s=p.heard_s, alive=alive, stale=stale))
        return out

    def _is_stale(self, peer: PeerState, now_s: float) -> bool:
        """Stale (see the module docstring): its liveliness token went away or it was not
        heard within ``stale_after_s`` of ``now_s``."""
        return peer.uav in self._lost or now_s - peer.heard_s > self.stale_after_s

    def take_heard(self, now_s: float) -> HeardPeers:
        """The live peers' last messages as sent and who was heard since the last call (see
        :class:`HeardPeers`); forgets the latter. A stale peer is left out of both."""
        live = {uav for uav, p in self._peers.items() if not self._is_stale(p, now_s)}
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
        """The own team message: state, every known target, the own visits since the last
        message and, when one is due, the full team map (taken: call once per publication;
        :attr:`last_map_reason` says why it carries a map, None when it does not).
        mission_complete defaults to :meth:`all_found`."""
        return TeamMessage(
            uav=self.own_uav, seq=seq, stamp_s=stamp_s,
            pos_ned_m=tuple(float(v) for v in np.asarray(pos_ned_m, dtype=float).reshape(3)),  # type: ignore[arg-type]
            vel_ned_m_s=tuple(float(v) for v in np.asarray(vel_ned_m_s, dtype=float).reshape(3)),  # type: ignore[arg-type]
            status=status, mission_complete=self.all_found() if mission_complete is None else mission_complete,
            targets_found=self.target_reports(), explored=self.take_new_cells(), explored_map=self._take_map())
