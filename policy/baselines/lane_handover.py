"""Handing a lost UAV's unswept lanes to the survivors next to it (``attrition`` worlds).

When a team loses a UAV mid-sweep, what is left unsearched is the rest of that UAV's first
sweep: its strip from where it stopped to the end. Planning every lane again over the survivors
(what the lawnmower did before 2026-12-18) throws the survivors' progress away: each one starts
a new, wider strip from scratch and sweeps again ground already swept, and on ``attrition`` (2
of 8 UAVs lost at 20-60 % of T) most of those new sweeps cannot end inside T. Here
(:func:`after_losses`) the survivors keep their first sweeps; the lost UAV's remainder is cut
into contiguous pieces, one for each of up to :data:`MAX_HELPERS` survivors whose strips are
nearest to the lost one in the row (:func:`helpers_of`), each piece appended to its helper's
first sweep (:func:`hand_over`); and the loops that follow the first sweeps are planned again
over the survivors from where their first sweeps now end (:func:`with_loops_over`), so the
loops cover the whole space without the lost UAV.

Why a static rule and not an online one. Deployed, every survivor computes the handover on its
own from what it heard (:class:`sitl_bridge.agent.sweep_policy.LaneSweepPolicy`), and two
survivors that disagree on it leave a gap or fly the same piece. So the choices depend only on
what all survivors know alike: the team plan (from the scenario), the strips' order, the step of
the loss, and the lost UAV's last known position; the survivors' own progress enters as the
plan's schedule (``step`` steps at ``speed`` along each plan), not as positions heard over a
lossy radio. Where a small difference remains (a loss heard a step apart), it moves a cut by a
step's flight, well inside the radar's reach.

What each piece means, in world units (x east, y north, z up):

- a UAV's *first sweep* is its plan's waypoints ``[0, cycle_end)``, flown from the plan's
  origin (:attr:`policy.baselines.sweep_plan.SweepPlan.cycle_end`); what follows is the loop;
- the lost UAV's *remainder* starts at the point of its first sweep nearest (3-D) to where it
  was last known (a failed UAV stops where it failed; deployed, its last team message), and
  runs to the end of its first sweep;
- each helper's *load* is the length of its first sweep left at ``step`` on the schedule, plus
  the transit (axis-aligned) from its first sweep's end to the nearer end of its piece and the
  piece itself; the cuts (on a grid of :data:`SPLIT_GRID` parts of the remainder) and the order
  of the helpers along it minimise the largest load (a bisection on that makespan, each helper
  in turn taking the longest piece it finishes within it).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from policy.baselines.sweep_plan import SweepPlan, with_transits

#: Candidate split points of a lost UAV's remainder: this many equal parts of its length.
SPLIT_GRID = 64
#: The most survivors a lost UAV's remainder is split between (the nearest strips in the row).
MAX_HELPERS = 4
#: Halvings of the makespan interval when splitting (a few millionths of the remainder).
BISECTIONS = 24


@dataclass(frozen=True)
class TeamPlan:
    """Every UAV's plan, unpadded: ``waypoints[u]`` (K_u, 3) world units, ``cycle_end[u]`` the
    number of them in its first sweep, ``wrap_to[u]`` the index its loop continues from after
    the last one, ``origin[u]`` (3,) where it started flying the plan, ``start_step`` the env
    step it started at (every UAV of a team plan starts together), ``rank[u]`` its strip's
    place in the row, west to east (the order of its first sweep's mean x when the plan was
    made; kept through handovers, which move a helper's mean toward the lost strip)."""

    waypoints: tuple[np.ndarray, ...]
    cycle_end: tuple[int, ...]
    wrap_to: tuple[int, ...]
    origin: np.ndarray
    start_step: int
    rank: np.ndarray


def team_plan(plan: SweepPlan, origin: np.ndarray, start_step: int) -> TeamPlan:
    """The :class:`TeamPlan` of a padded :class:`~policy.baselines.sweep_plan.SweepPlan` flown
    from ``origin`` (U, 3) world units since env step ``start_step``."""
    count = [int(c) for c in plan.count]
    waypoints = tuple(plan.waypoints[u, :c].copy() for u, c in enumerate(count))
    origin = np.asarray(origin, float).copy()
    mean_x = np.array([w[:c, 0].mean() if c else o[0]
                       for w, c, o in zip(waypoints, plan.cycle_end, origin, strict=True)])
    rank = np.argsort(np.argsort(mean_x, kind="stable"), kind="stable")
    return TeamPlan(waypoints, tuple(int(c) for c in plan.cycle_end), tuple(int(w) for w in plan.wrap_to),
                    origin, int(start_step), rank)


def _vertices(origin: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """(K + 1, 3) the path origin -> waypoints[0] -> ... as one array of vertices."""
    return np.vstack([np.asarray(origin, float)[None], np.asarray(waypoints, float).reshape(-1, 3)])


def leg_lengths(origin: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """(K,) world units: the length of each leg of the path origin -> waypoints[0] -> ..."""
    return np.linalg.norm(np.diff(_vertices(origin, waypoints), axis=0), axis=1)


def nearest_arc(origin: np.ndarray, waypoints: np.ndarray, pos: np.ndarray) -> float:
    """Arc length (world units, from ``origin``) of the point of the path nearest to ``pos``
    (3,); the first such point where several are as near."""
    points = _vertices(origin, waypoints)
    a, b = points[:-1], points[1:]
    seg = b - a
    length2 = np.einsum("ij,ij->i", seg, seg)
    f = np.clip(np.einsum("ij,ij->i", np.asarray(pos, float) - a, seg) / np.maximum(length2, 1e-18), 0.0, 1.0)
    dist = np.linalg.norm(a + f[:, None] * seg - pos, axis=1)
    i = int(np.argmin(dist + 1e-9 * np.arange(len(dist))))
    return float(leg_lengths(origin, waypoints)[:i].sum() + f[i] * np.sqrt(length2[i]))


def _cumulative(origin: np.ndarray, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path's vertices (K + 1, 3) and their arc lengths (K + 1,) world units from ``origin``."""
    return _vertices(origin, waypoints), np.concatenate([[0.0], np.cumsum(leg_lengths(origin, waypoints))])


def _interpolate(points: np.ndarray, cum: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """(N, 3) the points at arc lengths ``arcs`` (N,) of the path ``points`` with arcs ``cum``."""
    s = np.clip(np.asarray(arcs, float).reshape(-1), 0.0, cum[-1])
    i = np.minimum(np.searchsorted(cum, s, side="right") - 1, len(cum) - 2)
    seg = cum[i + 1] - cum[i]
    frac = np.divide(s - cum[i], seg, out=np.zeros_like(s), where=seg > 0)
    return points[i] + frac[:, None] * (points[i + 1] - points[i])


def points_at(origin: np.ndarray, waypoints: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """(N, 3) the points of the path origin -> waypoints[0] -> ... at arc lengths ``arcs`` (N,)
    world units from ``origin`` (clipped to the path)."""
    return _interpolate(*_cumulative(origin, waypoints), arcs)


def sub_path(origin: np.ndarray, waypoints: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """(M, 3) the points of the path between arc lengths ``s0 <= s1`` (world units from
    ``origin``): the point at s0, the waypoints strictly between, the point at s1."""
    points, cum = _cumulative(origin, waypoints)
    s0, s1 = float(np.clip(s0, 0.0, cum[-1])), float(np.clip(s1, 0.0, cum[-1]))
    inner = points[1:][(cum[1:] > s0 + 1e-9) & (cum[1:] < s1 - 1e-9)]
    ends = _interpolate(points, cum, np.array([s0, s1]))
    return np.vstack([ends[:1], inner, ends[1:]])


def path_length(points: np.ndarray) -> float:
    """World units along the polyline ``points`` (M, 3)."""
    return float(np.linalg.norm(np.diff(np.asarray(points, float), axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def transit_length(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """World units of the axis-aligned transit a -> b (z, then x, then y: the sweep's legs):
    (...,) for points a, b (..., 3) that broadcast, a 0-d array for two points."""
    return np.abs(np.asarray(b, float) - np.asarray(a, float)).sum(axis=-1)


def helpers_of(plan: TeamPlan, lost: int, members: np.ndarray, most: int = MAX_HELPERS) -> list[int]:
    """The survivors that take over ``lost``'s remainder: the ``most`` members whose strips are
    nearest to its strip in the row (by :attr:`TeamPlan.rank`; ties: the western one)."""
    rank = plan.rank
    alive = [u for u in range(len(rank)) if members[u] and u != lost]
    return sorted(alive, key=lambda u: (abs(int(rank[u]) - int(rank[lost])), int(rank[u])))[:most]


def first_sweep_left(plan: TeamPlan, uav: int, step: int, speed: float) -> float:
    """World units of ``uav``'s first sweep still to fly at env ``step`` on the plan's schedule
    (``speed`` world units a step from ``start_step``)."""
    total = float(leg_lengths(plan.origin[uav], plan.waypoints[uav][: plan.cycle_end[uav]]).sum())
    return max(total - max(step - plan.start_step, 0) * speed, 0.0)


def _piece_costs(cum: np.ndarray, reach: np.ndarray, loads: np.ndarray) -> np.ndarray:
    """(H, G, G): ``[k, a, b]`` the least load of helper k over the pieces [a, b'] with b' >= b
    of the gridded remainder (grid indices, ``cum`` (G,) arc lengths); a piece's load is the
    helper's load now, the transit from its first sweep's end to the nearer end of the piece
    (``reach`` (H, G)) and the piece; pieces with b' <= a cost inf. Non-decreasing in b, so the
    longest piece from a that fits a makespan ends at the count of entries within it, less one."""
    cost = (loads[:, None, None] + np.minimum(reach[:, :, None], reach[:, None, :])
            + (cum[None, None, :] - cum[None, :, None]))
    cost[:, ~np.triu(np.ones((len(cum), len(cum)), bool), k=1)] = np.inf
    return np.minimum.accumulate(cost[:, :, ::-1], axis=2)[:, :, ::-1]


def _fill(least: np.ndarray, orders: np.ndarray, makespans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Greedy pieces of the gridded remainder under ``makespans`` (P,), one fill per order of
    the helpers (``orders`` (P, H)): along the remainder, each helper in turn takes the longest
    piece [a, b] it can finish by then (``least``: :func:`_piece_costs`). Returns (fits (P,)
    bool: the pieces reach the remainder's end, pieces (P, H, 2): grid indices [a, b] of the
    piece of the order's j-th helper, b = -1 where it got none)."""
    n_orders, n_helpers = orders.shape
    n_grid = least.shape[-1]
    rows = least.reshape(-1, n_grid)  # row k * G + a: helper k's pieces from a
    a = np.zeros(n_orders, int)
    pieces = np.full((n_orders, n_helpers, 2), -1)
    limit = makespans[:, None]
    for j in range(n_helpers):
        b = np.count_nonzero(rows[orders[:, j] * n_grid + a] <= limit, axis=1) - 1
        took = b > a
        pieces[:, j, 0] = a
        pieces[:, j, 1] = np.where(took, b, -1)
        a = np.where(took, b, a)
    return a >= n_grid - 1, pieces


def _split(remainder: np.ndarray, ends: list[np.ndarray], loads: list[float]) -> list[np.ndarray | None]:
    """Each helper's piece of the remainder (M, 3), flown from the end nearer that helper's first
    sweep's end (``ends``), or None: the split, on a grid of :data:`SPLIT_GRID` points, and the
    helpers' order along the remainder that give the least makespan (module docstring; every
    order's bisection at once)."""
    total = path_length(remainder)
    grid = np.linspace(0.0, total, SPLIT_GRID + 1)
    origin, rest = remainder[0], remainder[1:]
    points = points_at(origin, rest, grid)
    reach = transit_length(np.asarray(ends, float)[:, None, :], points[None, :, :])  # (H, G)
    load = np.asarray(loads, float)
    least = _piece_costs(grid, reach, load)
    orders = np.array(list(itertools.permutations(range(len(ends)))), int)
    lo = np.full(len(orders), float(load.max()))
    hi = np.full(len(orders), float(load.max() + reach.max() + total))
    found, pieces = _fill(least, orders, hi)
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        fits, trial = _fill(least, orders, mid)
        lo, hi = np.where(fits, lo, mid), np.where(fits, mid, hi)
        pieces[fits] = trial[fits]
        found |= fits
    best: int | None = None
    for p in np.flatnonzero(found).tolist():  # the first order of the least makespan
        if best is None or hi[p] < hi[best] - 1e-9:
            best = p
    assert best is not None  # the upper bound always fits: one helper takes everything
    out: list[np.ndarray | None] = [None] * len(ends)
    for k, (a, b) in zip(orders[best].tolist(), pieces[best].tolist(), strict=True):
        if b < 0:
            continue
        piece = sub_path(origin, rest, grid[a], grid[b])
        out[k] = piece if reach[k, a] <= reach[k, b] else piece[::-1]
    return out


def hand_over(plan: TeamPlan, lost: int, last_pos: np.ndarray, members: np.ndarray, step: int,
              speed: float) -> TeamPlan | None:
    """The team plan after ``lost`` is gone at env ``step``, last known at ``last_pos`` (3,):
    its remainder split between its helpers (:func:`helpers_of`) and inserted into each
    helper's plan after its first sweep, with the sweep's axis-aligned transits
    (:func:`policy.baselines.sweep_plan.with_transits`); ``members`` (U,) bool are the UAVs
    still searching. The lost UAV's plan becomes its last known position (it stays); nothing
    changes for the others. None when there is nothing to hand over (its first sweep was done)
    or no member to hand it to."""
    members = np.asarray(members, bool)
    first, lost_origin = np.asarray(plan.waypoints[lost][: plan.cycle_end[lost]], float), plan.origin[lost]
    helpers = helpers_of(plan, lost, members)
    s_lost = nearest_arc(lost_origin, first, last_pos) if len(first) else 0.0
    total = float(leg_lengths(lost_origin, first).sum()) if len(first) else 0.0
    if not helpers or total - s_lost <= 1e-6:
        return None
    plan = without(plan, lost, last_pos)
    waypoints, cycle_end, wrap_to = list(plan.waypoints), list(plan.cycle_end), list(plan.wrap_to)
    remainder = sub_path(lost_origin, first, s_lost, total)
    ends = [np.asarray(plan.waypoints[h][plan.cycle_end[h] - 1], float) for h in helpers]
    loads = [first_sweep_left(plan, h, step, speed) for h in helpers]
    for h, piece, end_point in zip(helpers, _split(remainder, ends, loads), ends, strict=True):
        if piece is None:
            continue
        w, c = np.asarray(plan.waypoints[h], float), plan.cycle_end[h]
        detour = with_transits(end_point, list(piece))
        back = with_transits(piece[-1], [w[c]])[:-1] if c < len(w) else []  # w[c] itself follows
        inserted = detour + back
        waypoints[h] = np.vstack([w[:c], np.asarray(inserted), w[c:]])
        cycle_end[h] = c + len(detour)
        if plan.wrap_to[h] >= c:
            wrap_to[h] = plan.wrap_to[h] + len(inserted)
    return TeamPlan(tuple(waypoints), tuple(cycle_end), tuple(wrap_to), plan.origin, plan.start_step, plan.rank)


#: ``(starts (U, 3), members (U,) bool) -> SweepPlan``: the team's sweep over ``members`` from
#: ``starts`` (:func:`policy.baselines.sweep_plan.plan_sweep` with the controller's settings).
PlanFn = Callable[[np.ndarray, np.ndarray], SweepPlan]


def without(plan: TeamPlan, lost: int, last_pos: np.ndarray) -> TeamPlan:
    """``plan`` with ``lost``'s row replaced by its last known position (it stays there)."""
    waypoints, cycle_end, wrap_to = list(plan.waypoints), list(plan.cycle_end), list(plan.wrap_to)
    waypoints[lost], cycle_end[lost], wrap_to[lost] = np.asarray(last_pos, float)[None].copy(), 1, 0
    origin = plan.origin.copy()
    origin[lost] = np.asarray(last_pos, float)
    return TeamPlan(tuple(waypoints), tuple(cycle_end), tuple(wrap_to), origin, plan.start_step, plan.rank)


def with_loops_over(plan: TeamPlan, members: np.ndarray, sweep: PlanFn) -> TeamPlan:
    """``plan`` with every member's loop (what follows its first sweep) replaced by its row of
    the team's sweep over ``members`` from where their first sweeps end, so that the loops cover
    the whole space again without the lost UAVs. The first sweeps stay as they are."""
    members = np.asarray(members, bool)
    ends = np.array([w[c - 1] if c else o for w, c, o in zip(plan.waypoints, plan.cycle_end, plan.origin,
                                                               strict=True)], float)
    loops = sweep(ends, members)
    waypoints, wrap_to = list(plan.waypoints), list(plan.wrap_to)
    for u in np.flatnonzero(members).tolist():
        c, n = plan.cycle_end[u], int(loops.count[u])
        waypoints[u] = np.vstack([plan.waypoints[u][:c], loops.waypoints[u, :n]])
        wrap_to[u] = c + int(loops.wrap_to[u])
    return TeamPlan(tuple(waypoints), plan.cycle_end, tuple(wrap_to), plan.origin, plan.start_step, plan.rank)


def after_losses(plan: TeamPlan, lost: Sequence[int], positions: np.ndarray, members: np.ndarray, step: int,
                 speed: float, sweep: PlanFn) -> TeamPlan:
    """The team plan once the UAVs ``lost`` are gone at env ``step``, last known at their rows of
    ``positions`` (U, 3) world units, ``members`` (U,) bool the UAVs still searching: the rest
    of each one's first sweep handed over in turn (:func:`hand_over`; nothing when it had flown
    it all), then the members' loops planned again over the members, once
    (:func:`with_loops_over`: a loop planned between two handovers would be replaced by the
    next, which changes only what follows the first sweeps). A member already flying its loop
    goes on from where it is to its new loop, or to its share of the lost lanes first."""
    positions = np.asarray(positions, float)
    for u in lost:
        handed = hand_over(plan, u, positions[u], members, step, speed)
        plan = handed if handed is not None else without(plan, u, positions[u])
    return with_loops_over(plan, members, sweep)
