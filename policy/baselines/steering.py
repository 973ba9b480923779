"""Safe moves toward a goal, with the obstacle detour every baseline shares; batched over (E, U).

Following a leg. :func:`leg_displacement` turns (position, leg origin, leg goal) into a desired
displacement: with discrete moves it first corrects a cross-track error larger than half a step,
then flies along the leg; components within half a step count as done.

Staying safe. Each candidate move (the action set's moves; for ``continuous`` the desired
vector, the six axis moves, hover and the detour's blocked direction) is checked one step
ahead against the hazards the team knows: obstacles within radar range (at their forecast
position, see :func:`policy.baselines.base.sensed_obstacles`) with a clearance of
``avoid_distance + margin`` from their surface (the env reverses moves within avoid_distance,
eq. 14), active peers with ``separation + speed + margin`` (they may move a step), and the
walls (a move out of the space is reset by eq. 16). The env's own reflex then never fires.

The detour (a small bug algorithm). When the desired move is unsafe the UAV remembers it as
the blocked direction B, picks a side step D perpendicular to B that leads away from the
blocking hazard (ties: toward the larger vertical room), and from then on flies B whenever B
is safe, else D (a new D when D is blocked too; a peer dead ahead is passed on the right, so
two UAVs flying at each other step apart instead of the same way, and stepped round before B
is flown again). It resumes normal following once the desired move is safe and does not undo
D, or once the blocking hazard lies behind it along B, or after ``max_detour_steps``. Without
this, a sweep that meets an obstacle head-on oscillates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policy.baselines.base import TeamWorld, sensed_obstacles
from sim.actions import ActionSet, nearest_discrete_action

_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)


@dataclass(frozen=True)
class LegCommand:
    """What :func:`leg_displacement` asks for, per UAV: desired and forward (E,U,3) world units
    per step (forward = the plain along-leg move, the fallback when a cross-track correction is
    blocked); arrived (E,U) within tolerance of the goal; passed (E,U) level with the goal or
    beyond it along the leg; remaining (E,U) world units still to fly along the leg."""

    desired: np.ndarray
    forward: np.ndarray
    arrived: np.ndarray
    passed: np.ndarray
    remaining: np.ndarray


def leg_displacement(pos: np.ndarray, origin: np.ndarray, goal: np.ndarray, speed: float, discrete: bool,
                     can_south: bool = True, cross_track: bool = True) -> LegCommand:
    """The move that flies the leg origin -> goal (see :class:`LegCommand`).

    pos, origin, goal (E,U,3) world units. Discrete: a cross-track error above speed/2 is
    corrected first (largest axis), then the leg is flown; axes within speed/2 are done.
    Continuous: cross-track correction plus up to one step along the leg. ``can_south`` False
    drops -y components (paper5 cannot fly south).
    """
    delta = goal - pos
    tol = speed / 2.0 if discrete else 1e-4
    arrived = np.abs(delta).max(axis=-1) <= tol if discrete else np.linalg.norm(delta, axis=-1) <= tol
    lane = goal - origin
    length = np.linalg.norm(lane, axis=-1, keepdims=True)
    direction = np.where(length > 1e-9, lane / np.maximum(length, 1e-12), 0.0)
    along = np.sum(delta * direction, axis=-1, keepdims=True)
    cross = delta - along * direction if cross_track else np.zeros_like(delta)
    if not can_south:
        cross[..., 1] = np.maximum(cross[..., 1], 0.0)
        delta = delta.copy()
        delta[..., 1] = np.maximum(delta[..., 1], 0.0)
    if not discrete:
        forward = direction * np.clip(along, -speed, speed)
        desired = np.where(length > 1e-9, cross + forward, delta)
    else:
        largest = np.argmax(np.abs(cross), axis=-1)[..., None]
        correction = np.zeros_like(cross)
        np.put_along_axis(correction, largest, np.take_along_axis(cross, largest, -1), -1)
        big_cross = np.abs(cross).max(axis=-1, keepdims=True) > tol
        desired = np.where(big_cross, correction, np.where(np.abs(delta) > tol, delta, 0.0))
        forward = np.where(np.abs(direction * along) > tol, direction * along, 0.0)
    done = arrived[..., None]
    return LegCommand(desired=np.where(done, 0.0, desired), forward=np.where(done, 0.0, forward),
                      arrived=arrived, passed=along[..., 0] <= tol, remaining=along[..., 0])


def blocked_points(env: TeamWorld, points: np.ndarray, margin: float = 0.1) -> np.ndarray:
    """(E,U) bool: points (E,U,3) that no safe move can reach, because they lie within one step
    of a known obstacle's keep-out (surface distance <= avoid_distance + margin + speed)."""
    obs = sensed_obstacles(env)
    if obs.radius.shape[1] == 0:
        return np.zeros(points.shape[:2], bool)
    diff = points[:, :, None, :] - obs.predicted_pos[:, None, :, :]
    surface = np.sqrt(np.einsum("euok,euok->euo", diff, diff)) - obs.radius[:, None, :]
    keep = env.scenario.uav.avoid_distance + margin + env.scenario.uav.speed
    return ((surface <= keep) & obs.known[:, None, :]).any(axis=2)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)


def _take(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """a (E,U,C[,...]) at candidate idx (E,U) -> (E,U[,...])."""
    index = idx.reshape(idx.shape + (1,) * (a.ndim - 2))
    return np.take_along_axis(a, index, axis=2)[:, :, 0]


class Steering:
    """Picks safe actions for desired displacements, with the detour of the module docstring."""

    def __init__(self, env: TeamWorld, margin: float = 0.1, max_detour_steps: int = 60) -> None:
        self.scenario = env.scenario
        self.action_set: ActionSet = env.action_set
        self.speed = float(env.scenario.uav.speed)
        self.margin = float(margin)
        self.max_detour_steps = int(max_detour_steps)
        self.size = np.asarray(env.scenario.space.size, float)
        self.discrete = self.action_set.is_discrete
        dirs = self.action_set.directions
        hover = np.flatnonzero(~dirs.any(axis=1)) if dirs is not None else np.zeros(0, np.int64)
        self._hover = int(hover[0]) if hover.size else None
        self.reset(env.n_envs, env.n_uav)

    def reset(self, n_envs: int, n_uav: int) -> None:
        """Forget every detour."""
        shape = (n_envs, n_uav)
        self.in_detour = np.zeros(shape, bool)
        self.blocked = np.zeros(shape + (3,))
        self.side = np.zeros(shape, np.int64)
        self.hazard = np.zeros(shape, np.int64)
        self.detour_steps = np.zeros(shape, np.int64)

    def clear(self, rows: np.ndarray) -> None:
        """Forget the detours of the worlds where ``rows`` (E,) is True, or of the UAVs where
        ``rows`` (E,U) is True (a UAV on a new leg: the old blocked direction no longer applies)."""
        self.in_detour[rows] = False
        self.detour_steps[rows] = 0

    # ----------------------------------------------------------------- candidates and hazards
    def _candidates(self, desired: np.ndarray, fallback: np.ndarray,
                    last_move: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """-> cand (E,U,C,3) displacements and the indices (E,U) of the preferred move, the
        fallback move and the detour's blocked direction."""
        E, U = desired.shape[:2]
        if self.discrete:
            dirs = self.action_set.directions
            assert dirs is not None  # a discrete action set has its directions
            cand = np.broadcast_to(dirs * self.speed, (E, U, *dirs.shape))
            still = np.linalg.norm(desired, axis=-1) < 1e-9
            preferred = nearest_discrete_action(self.action_set, desired)
            if self._hover is None:  # no hover: hold by flying back the way it came
                back = nearest_discrete_action(self.action_set, -last_move + np.array([1e-6, 0, 0]))
                preferred = np.where(still, back, preferred)
            blocked_idx = nearest_discrete_action(self.action_set, self.blocked + 1e-12)
            fallback_idx = np.where(np.linalg.norm(fallback, axis=-1) < 1e-9, preferred,
                                    nearest_discrete_action(self.action_set, fallback))
            return cand, preferred, fallback_idx, blocked_idx
        extra = np.stack([desired, fallback], axis=2)
        extra = extra * np.minimum(1.0, self.speed / np.maximum(np.linalg.norm(extra, axis=-1, keepdims=True), 1e-12))
        fixed = np.concatenate([_AXES * self.speed, np.zeros((1, 3))])
        cand = np.concatenate([np.broadcast_to(fixed, (E, U, 7, 3)), extra,
                               (self.blocked * self.speed)[:, :, None]], axis=2)
        return cand, np.full((E, U), 7), np.full((E, U), 8), np.full((E, U), 9)

    def _hazards(self, env: TeamWorld) -> tuple[np.ndarray, np.ndarray]:
        """Hazard centres (E,U,H,3) and keep-out radii (E,U,H), H = obstacles then peers; an
        unknown obstacle, an inactive peer or the UAV itself gets radius -inf (never in the way)."""
        st = env.state
        E, U = st.uav_pos.shape[:2]
        obs = sensed_obstacles(env)
        O = obs.radius.shape[1]
        centres = np.concatenate([np.broadcast_to(obs.predicted_pos[:, None], (E, U, O, 3)),
                                  np.broadcast_to(st.uav_pos[:, None], (E, U, U, 3))], axis=2)
        ob_keep = np.where(obs.known, obs.radius + self.scenario.uav.avoid_distance + self.margin, -np.inf)
        peer_keep = np.where(st.uav_active, self.scenario.uav.separation + self.speed + self.margin, -np.inf)
        peer_keep = np.broadcast_to(peer_keep[:, None, :], (E, U, U)).copy()
        peer_keep[:, np.arange(U), np.arange(U)] = -np.inf
        keep = np.concatenate([np.broadcast_to(ob_keep[:, None], (E, U, O)), peer_keep], axis=2)
        return centres, keep

    def _clearance(self, pos: np.ndarray, cand: np.ndarray, centres: np.ndarray,
                   keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Min clearance (E,U,C) of each candidate (-inf outside the space) and the hazard index."""
        proposed = pos[:, :, None, :] + cand
        diff = proposed[:, :, :, None, :] - centres[:, :, None, :, :]
        clear = np.sqrt(np.einsum("euchk,euchk->euch", diff, diff)) - keep[:, :, None, :]
        worst = np.argmin(clear, axis=3) if clear.shape[3] else np.zeros(clear.shape[:3], np.int64)
        low = clear.min(axis=3) if clear.shape[3] else np.full(clear.shape[:3], np.inf)
        inside = ((proposed >= 1e-6) & (proposed <= self.size - 1e-6)).all(axis=-1)
        return np.where(inside, low, -np.inf), worst

    # ----------------------------------------------------------------- the detour's hazard
    def _hazard_pos(self, centres: np.ndarray) -> np.ndarray:
        """(E,U,3) the centre of the hazard each UAV's detour is about (``centres`` (E,U,H,3))."""
        return np.take_along_axis(centres, self.hazard[:, :, None, None], axis=2)[:, :, 0]

    def _hazard_is_peer(self, centres: np.ndarray) -> np.ndarray:
        """(E,U) bool: the detour's hazard is a peer (hazards are the obstacles, then the U UAVs)."""
        return self.hazard >= centres.shape[2] - centres.shape[1]

    # ----------------------------------------------------------------- the choice
    def _side_step(self, pos: np.ndarray, unit: np.ndarray, safe: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """Index (E,U) of the side step D for the current detours (module docstring)."""
        away = pos - self._hazard_pos(centres)
        away -= np.sum(away * self.blocked, axis=-1, keepdims=True) * self.blocked
        room = np.where(self.size[2] - pos[..., 2] >= pos[..., 2], 1.0, -1.0)
        fallback = np.zeros_like(pos)
        fallback[..., 2] = room
        # A peer dead ahead: both would step the same way (toward the larger vertical room) and
        # meet again, for ever. Each keeps to the right of its own blocked direction instead
        # (B x up; for a vertical B, east when climbing, west when descending), which for two
        # UAVs flying at each other are opposite sides.
        peer_ahead = self._hazard_is_peer(centres)
        right = np.cross(self.blocked, np.array([0.0, 0.0, 1.0]))
        vertical = np.linalg.norm(right, axis=-1) < 1e-6
        right[vertical] = 0.0
        right[..., 0] = np.where(vertical, np.sign(self.blocked[..., 2] + 1e-12), right[..., 0])
        fallback = np.where(peer_ahead[..., None], _unit(right), fallback)
        away = np.where(np.linalg.norm(away, axis=-1, keepdims=True) > 1e-3, _unit(away), fallback)
        along_b = np.einsum("euck,euk->euc", unit, self.blocked)
        moving = np.linalg.norm(unit, axis=-1) > 0.5
        old = _take(unit, self.side)
        score = np.einsum("euck,euk->euc", unit, away) + 1e-3 * unit[..., 2] * room[..., None]
        score = score - 2.0 * (np.einsum("euck,euk->euc", unit, old) < -0.5) * self.in_detour[..., None]
        perpendicular = (np.abs(along_b) < 0.5) & moving & safe
        backing = moving & safe & (along_b < 0.5)
        score = np.where(perpendicular, score, np.where(backing, score - 10.0, -np.inf))
        return np.argmax(score, axis=2)

    def _enter_or_leave(self, pos: np.ndarray, unit: np.ndarray, safe: np.ndarray,
                        worst: np.ndarray, centres: np.ndarray, preferred: np.ndarray,
                        fallback_idx: np.ndarray) -> np.ndarray:
        """Update the detour state for this step (module docstring); returns (E,U) bool, the UAVs
        that take their fallback move instead of a blocked desired move."""
        safe_p = _take(safe, preferred)
        p_unit = _take(unit, preferred)
        still = np.linalg.norm(p_unit, axis=-1) < 0.5
        behind = np.sum((self._hazard_pos(centres) - pos) * self.blocked, axis=-1) < 0.0
        undo = np.sum(p_unit * _take(unit, self.side), axis=-1) < -0.5
        leave = self.in_detour & ((safe_p & (~undo | behind)) | (self.detour_steps >= self.max_detour_steps))
        self.in_detour &= ~leave
        use_fallback = ~self.in_detour & ~safe_p & _take(safe, fallback_idx) & (
            np.linalg.norm(_take(unit, fallback_idx), axis=-1) > 0.5)
        enter = ~self.in_detour & ~safe_p & ~still & ~use_fallback
        self.blocked = np.where(enter[..., None], p_unit, self.blocked)
        self.hazard = np.where(enter, _take(worst, preferred), self.hazard)
        self.detour_steps = np.where(enter, 0, self.detour_steps)
        if enter.any():
            self.side = np.where(enter, self._side_step(pos, unit, safe, centres), self.side)
        self.in_detour |= enter
        return use_fallback

    def choose(self, env: TeamWorld, desired: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
        """Actions (E,U) int64 (or (E,U,3) float for continuous) realising ``desired`` (E,U,3) safely.

        ``fallback`` (E,U,3), optional: a move taken instead of a blocked ``desired`` move without
        starting a detour (a sweep's plain forward move when a cross-track correction is blocked).
        """
        st = env.state
        pos = st.uav_pos
        fallback = np.zeros_like(desired) if fallback is None else fallback
        cand, preferred, fallback_idx, _ = self._candidates(desired, fallback, st.uav_vel)
        centres, keep = self._hazards(env)
        clear, worst = self._clearance(pos, cand, centres, keep)
        safe = clear > 0.0
        unit = _unit(cand)
        use_fallback = self._enter_or_leave(pos, unit, safe, worst, centres, preferred, fallback_idx)
        if not self.discrete:  # the blocked-direction candidate changed with ``blocked``
            cand, preferred, fallback_idx, _ = self._candidates(desired, fallback, st.uav_vel)
            clear, _ = self._clearance(pos, cand, centres, keep)
            safe, unit = clear > 0.0, _unit(cand)
        *_, blocked_idx = self._candidates(desired, fallback, st.uav_vel)
        safe_b, safe_d = _take(safe, blocked_idx), _take(safe, self.side)
        # A detour round a peer: the peer moves too, so B being safe this step says little about
        # the next. While the peer is still in the way (within its keep-out of the line along B)
        # the UAV steps aside first, choosing its side afresh each step.
        peer_detour = self.in_detour & self._hazard_is_peer(centres)
        offset = pos - self._hazard_pos(centres)
        lateral = offset - np.sum(offset * self.blocked, axis=-1, keepdims=True) * self.blocked
        in_the_way = peer_detour & (np.linalg.norm(lateral, axis=-1) < np.take_along_axis(keep, self.hazard[..., None],
                                                                                          axis=2)[..., 0])
        renew = (self.in_detour & ~safe_b & ~safe_d) | peer_detour
        if renew.any():
            self.side = np.where(renew, self._side_step(pos, unit, safe, centres), self.side)
            safe_d = _take(safe, self.side)
        aside = in_the_way & safe_d & (np.abs(np.sum(_take(unit, self.side) * self.blocked, axis=-1)) < 0.5)
        plain = np.where(use_fallback, fallback_idx, preferred)
        choice = np.where(self.in_detour, np.where(safe_b & ~aside, blocked_idx, self.side), plain)
        bad = ~_take(safe, choice)
        moving = np.linalg.norm(unit, axis=-1) > 0.5
        evade = np.argmax(np.where(moving, clear, clear - 1e-6), axis=2)
        choice = np.where(bad, evade, choice)
        self.detour_steps += self.in_detour
        if self.discrete:
            return choice.astype(np.int64)
        return _take(cand, choice)
