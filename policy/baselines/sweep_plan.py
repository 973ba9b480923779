"""Lane geometry of the coordinated boustrophedon sweep, from the radar and the space.

The search region (where targets may lie) is the space shrunk by ``margin`` on every side
(the scenario's ``random_layout.margin`` when it has one, else :data:`DEFAULT_REGION_MARGIN`).
It is divided in x into one strip per UAV (UAVs take strips in the order of their start x).

A lane is a straight pass at one altitude. A target at cross-track offset ``dx`` and height
offset ``dz`` from a lane is seen when ``dx^2 + dz^2 <= R^2``; to be seen on at least ``k``
steps of the pass (each step detects with probability p, so a target at the worst spot is
missed with probability ``(1 - p)^k <= miss_prob``) it must satisfy
``dx^2 + dz^2 <= R_eff^2 = R^2 - (k * speed / 2)^2``. With ``n_x`` lanes per strip of width
``W`` and ``n_z`` altitude layers over a height ``H``, every point is covered when
``(W / (2 n_x))^2 + (H / (2 n_z))^2 <= R_eff^2``; we take the (n_x, n_z) of least flight
length (ties: fewer layers). Lanes stop ``slack = sqrt(R_eff^2 - (W/2n_x)^2 - (H/2n_z)^2)``
inside the region's ends, which they still cover.

Four patterns (``pattern``). ``coverage`` (the lawnmower's) is the least flight that sees every
point of the search region, for targets that stay where they are. ``herding`` is for targets
that flee the UAVs they sense (``evasive``): a target pushed away by the team's row of lanes
ends up where the row's radar reaches least, against the floor or the ceiling half-way between
two lanes (or between the outer lane and a side wall), and pinned against the end wall the row
flies toward. Those corners are outside the search region (targets start inside it, but flee to
the walls), and on ``evasive`` the coverage layout misses them by 0.08 units (a lane at 1.8
reaches 3.08 units to the floor half-way to the next lane; the radar reaches 3), so the
fleeing targets sit there. The herding layout covers the whole space with the walls: with
half-gap ``h`` between lanes (a strip of width ``W`` and ``n_x`` lanes: ``h = W / (2 n_x)``) and
lane ends ``e`` from the end walls (one step, ``e = speed``), the radar at a lane reaches a
height ``dz = sqrt(R^2 - h^2 - e^2)`` in the corner where the lane boundary meets the end wall;
the outer layers fly ``dz`` from the floor and the ceiling and the layers between them at most
``2 dz`` apart, so every point of the space's cross-section is within ``R`` of a lane (``R`` is
the radar range itself: a pinned target is scanned on many steps, so the per-scan detection
probability needs no allowance). The least-flight (n_x, n_z) is taken as for coverage. With a
discrete action set the altitudes and lane ends are moved onto each UAV's step grid (its start
plus whole steps) toward the wall they face, so the corners stay within reach; ``evasive``: 8
lanes 5 units apart, layers at 1.6 and 4.4, lane ends 0.2 from the walls. The passes take the
layers in turn and the plan loops forward (north at the first layer, south at the second, north
at the first again, ...; an odd number of passes per cycle is doubled), so each turn at an end
wall changes layer in the corner where the last pass pinned the targets it could not reach; the
coverage pattern flies its lanes back in reverse instead, which repeats the last pass's layer.

``drift`` is for targets that wander (random walk): between two passes such a target is
somewhere else, so what finds it is the share of the cross-section the pass that meets it
covers, not what the passes cover together. Its lanes and lane ends are the herding pattern's
(the whole space, one step from the end walls); its layers are the fewest that cover each lane's
own column from floor to ceiling in every pass (``n_z = ceil(H / 2R)``, at the centres of equal
bands): on the 6-unit-high worlds one layer at mid-height, whose passes each see 86 % of the
cross-section where a coverage pass at 1.8 or 4.2 sees 73 %. It never sees the floor and ceiling
half-way between lanes, so it is for moving targets only. Its passes are flown as herding's.

``pooled`` is for teams that may lose UAVs (``attrition``). The coverage layout is chosen strip by
strip (every UAV the same lanes and layers over its own strip), so a strip width that almost fits
one layer gets two. The pooled layout lays the lanes over the whole width of the search region
(:func:`choose_pooled_geometry`, the coverage condition of the whole region, not of each strip)
and deals them to the UAVs in the row's order in contiguous runs whose counts differ by at most
one (:func:`dealt_lanes`); it takes the fewest passes for the busiest UAV, then the fewest in all.
On the 40 x 40 x 6 worlds: 12 lanes 3.25 apart at one layer at mid-height (12 passes where the
coverage layout flies 16), dealt 1, 2, 1, 2, ...: the busiest UAVs fly two passes as before, the
others one, and that spare is what a lost UAV's lanes need
(:mod:`policy.baselines.lane_handover`). Its passes loop as coverage's do. A team with more UAVs
than the region needs lanes gets a lane each (narrower spacing), so that no UAV waits idle in
the start row while the others' lanes begin beside it.

Action sets that can fly south (-Y) sweep north-south lanes (lanes run along y, spaced in x).
``paper5`` cannot: one lane per strip simply flies north; otherwise it sweeps east-west rows
stepping north, each row flown at every altitude layer before the next.

All legs are axis-aligned (altitude first, then x, then y) so discrete axis moves follow them
exactly. World units throughout (x east, y north, z up).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from sim.actions import ActionSet
from sim.scenario import Scenario

DEFAULT_REGION_MARGIN = 0.5
MAX_LAYERS = 8
#: Lane patterns of :func:`plan_sweep` (module docstring).
SWEEP_PATTERNS = ("coverage", "herding", "drift", "pooled")


@dataclass(frozen=True)
class SweepGeometry:
    """The chosen lane layout. region_lo/hi (3,) world units; n_lanes per strip across it;
    altitudes (n_z,); lane_half_width, layer_half_height and end_slack in world units."""

    region_lo: np.ndarray
    region_hi: np.ndarray
    n_lanes: int
    altitudes: tuple[float, ...]
    lane_half_width: float
    layer_half_height: float
    end_slack: float
    north_only: bool


@dataclass(frozen=True)
class SweepPlan:
    """Waypoints per UAV, padded: waypoints (U, K, 3); count (U,) valid entries; wrap_to (U,)
    the index the sweep continues from after the last waypoint (the plan loops); cycle_end (U,)
    the number of waypoints of the first sweep, before the loop's repetition begins (what is
    left of it is what a lost UAV hands over: :mod:`policy.baselines.lane_handover`)."""

    waypoints: np.ndarray
    count: np.ndarray
    wrap_to: np.ndarray
    geometry: SweepGeometry
    cycle_end: np.ndarray


def can_fly(action_set: ActionSet, direction: tuple[float, float, float]) -> bool:
    """Whether the set has a move along ``direction`` (the continuous set has every move)."""
    if action_set.directions is None:
        return True
    return bool((action_set.directions @ np.asarray(direction, float) > 0.99).any())


def effective_radius(radar_range: float, speed: float, detection_prob: float, miss_prob: float = 1e-3) -> float:
    """R_eff of the module docstring: the offset within which a pass sees a target on >= k steps."""
    k = 1 if detection_prob >= 1.0 else math.ceil(math.log(miss_prob) / math.log(1.0 - detection_prob))
    return math.sqrt(max(radar_range ** 2 - (k * speed / 2.0) ** 2, 1e-12))


def search_region(scenario: Scenario, margin: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the region the sweep must cover, world units."""
    if margin is None:
        rl = scenario.random_layout
        margin = rl.margin if (scenario.layout == "random" and rl is not None) else DEFAULT_REGION_MARGIN
    size = np.asarray(scenario.space.size, float)
    margin_v = np.minimum(float(margin), size / 4.0)
    return margin_v.copy(), size - margin_v


def choose_geometry(scenario: Scenario, action_set: ActionSet, margin: float | None = None,
                    miss_prob: float = 1e-3, n_strips: int | None = None) -> SweepGeometry:
    """The least-flight (n_x lanes, n_z layers) layout that covers the region (module docstring),
    split into ``n_strips`` strips (default: one per UAV of the scenario)."""
    lo, hi = search_region(scenario, margin)
    width = (hi[0] - lo[0]) / (scenario.n_uav if n_strips is None else max(int(n_strips), 1))
    height, length = hi[2] - lo[2], hi[1] - lo[1]
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed,
                             scenario.sensing.target_detection_prob, miss_prob)
    north_only = not can_fly(action_set, (0.0, -1.0, 0.0))
    best: tuple[float, int, int] | None = None
    for n_z in range(1, MAX_LAYERS + 1):
        half_h = height / (2 * n_z)
        if half_h >= r_eff:
            continue
        n_x = max(1, math.ceil(width / (2.0 * math.sqrt(r_eff ** 2 - half_h ** 2)) - 1e-9))
        lanes = n_x * n_z
        if north_only and lanes > 1:  # east-west rows stepping north: rows spaced like lanes
            n_rows = max(1, math.ceil(length / (2.0 * math.sqrt(r_eff ** 2 - half_h ** 2)) - 1e-9))
            cost = n_rows * n_z * width + length
        else:
            cost = lanes * length + n_x * width + height
        if best is None or cost < best[0] - 1e-9:
            best = (cost, n_x, n_z)
    if best is None:
        raise ValueError(f"scenario '{scenario.name}': radar_range {scenario.uav.radar_range} is too short to "
                         f"sweep a {height:g}-unit-high region in <= {MAX_LAYERS} layers")
    _, n_x, n_z = best
    half_h = height / (2 * n_z)
    if north_only and n_x * n_z > 1:
        n_lanes = max(1, math.ceil(length / (2.0 * math.sqrt(r_eff ** 2 - half_h ** 2)) - 1e-9))
        half_w = length / (2 * n_lanes)
        slack = math.sqrt(max(r_eff ** 2 - half_w ** 2 - half_h ** 2, 0.0))
    else:
        n_lanes, half_w = n_x, width / (2 * n_x)
        slack = math.sqrt(max(r_eff ** 2 - half_w ** 2 - half_h ** 2, 0.0))
    altitudes = tuple(float(lo[2] + (k + 0.5) * height / n_z) for k in range(n_z))
    return SweepGeometry(region_lo=lo, region_hi=hi, n_lanes=n_lanes, altitudes=altitudes,
                         lane_half_width=half_w, layer_half_height=half_h, end_slack=slack,
                         north_only=north_only)


def choose_whole_space_geometry(scenario: Scenario, action_set: ActionSet, n_strips: int | None = None,
                                pattern: str = "herding") -> SweepGeometry:
    """The layout of the ``herding`` or ``drift`` pattern (module docstring) over the whole space,
    ``n_strips`` strips (default: one per UAV): the least-flight number of lanes per strip whose
    radar reaches past the lane boundary at the end walls, lane ends one step from the end walls,
    and the pattern's layers. ValueError when the action set cannot fly south (both patterns fly
    their lanes north and south, pass after pass) or no layout of at most :data:`MAX_LAYERS`
    layers does."""
    if pattern_flown(pattern, action_set) != pattern:
        raise ValueError(f"scenario '{scenario.name}': the {pattern} sweep flies lanes north and south, and action set "
                         f"'{scenario.uav.action_set}' cannot fly south (use the lawnmower)")
    size = np.asarray(scenario.space.size, float)
    width = size[0] / (scenario.n_uav if n_strips is None else max(int(n_strips), 1))
    height, length = float(size[2]), float(size[1])
    radar, end_gap = scenario.uav.radar_range, scenario.uav.speed
    best: tuple[float, int, int, float] | None = None
    for n_x in range(1, 65):
        half_w = width / (2 * n_x)
        budget = radar ** 2 - half_w ** 2 - end_gap ** 2
        if budget <= 0.0:
            continue
        reach = math.sqrt(budget)
        if pattern == "drift":  # the lane's own column, floor to ceiling, in every pass
            n_z = max(1, math.ceil(height / (2.0 * radar) - 1e-9))
        else:  # every corner at the lane boundary within reach of the outer layers, layers <= 2 reach apart
            n_z = 1 if height <= 2.0 * reach else 1 + math.ceil((height - 2.0 * reach) / (2.0 * reach) - 1e-9)
        if n_z > MAX_LAYERS:
            continue
        cost = n_x * n_z * length + n_x * width + height
        if best is None or cost < best[0] - 1e-9:
            best = (cost, n_x, n_z, reach)
    if best is None:
        raise ValueError(f"scenario '{scenario.name}': radar_range {radar} cannot reach the floor and ceiling between "
                         f"lanes of strips {width:g} units wide in <= {MAX_LAYERS} layers")
    _, n_x, n_z, reach = best
    if pattern == "drift" or n_z == 1:
        altitudes = tuple(float((k + 0.5) * height / n_z) for k in range(n_z))
    else:
        altitudes = tuple(reach + k * (height - 2.0 * reach) / (n_z - 1) for k in range(n_z))
    return SweepGeometry(region_lo=np.zeros(3), region_hi=size.copy(), n_lanes=n_x, altitudes=altitudes,
                         lane_half_width=width / (2 * n_x), layer_half_height=reach, end_slack=end_gap,
                         north_only=False)


def choose_pooled_geometry(scenario: Scenario, action_set: ActionSet, margin: float | None = None,
                           miss_prob: float = 1e-3, n_members: int | None = None
                           ) -> tuple[SweepGeometry, list[float]]:
    """The ``pooled`` layout (module docstring): lanes over the whole width of the search region
    (not strip by strip) and the layers, chosen for the fewest passes the busiest UAV flies
    (``ceil(lanes * layers / n_members)``) and then the fewest passes in all; at least one lane
    per member. Returns the
    geometry (``n_lanes`` the team's lanes in all, ``lane_half_width`` their half-spacing) and
    the lanes' x, west to east, world units."""
    lo, hi = search_region(scenario, margin)
    n = scenario.n_uav if n_members is None else max(int(n_members), 1)
    width, height = hi[0] - lo[0], hi[2] - lo[2]
    r_eff = effective_radius(scenario.uav.radar_range, scenario.uav.speed,
                             scenario.sensing.target_detection_prob, miss_prob)
    best: tuple[tuple[int, int], int, int] | None = None
    for n_z in range(1, MAX_LAYERS + 1):
        half_h = height / (2 * n_z)
        if half_h >= r_eff:
            continue
        lanes = max(1, math.ceil(width / (2.0 * math.sqrt(r_eff ** 2 - half_h ** 2)) - 1e-9), n)  # none idle
        key = (math.ceil(lanes * n_z / n), lanes * n_z)
        if best is None or key < best[0]:
            best = (key, lanes, n_z)
    if best is None:
        raise ValueError(f"scenario '{scenario.name}': radar_range {scenario.uav.radar_range} is too short to "
                         f"sweep a {height:g}-unit-high region in <= {MAX_LAYERS} layers")
    _, lanes, n_z = best
    half_w, half_h = width / (2 * lanes), height / (2 * n_z)
    geo = SweepGeometry(region_lo=lo, region_hi=hi, n_lanes=lanes,
                        altitudes=tuple(float(lo[2] + (k + 0.5) * height / n_z) for k in range(n_z)),
                        lane_half_width=half_w, layer_half_height=half_h,
                        end_slack=math.sqrt(max(r_eff ** 2 - half_w ** 2 - half_h ** 2, 0.0)), north_only=False)
    return geo, [float(lo[0] + (j + 0.5) * width / lanes) for j in range(lanes)]


def dealt_lanes(n_lanes: int, n_members: int) -> list[range]:
    """The lanes (indices west to east) of each of ``n_members`` UAVs in the row's order: contiguous
    runs, ``floor(k * L / n)`` to ``floor((k + 1) * L / n)``, so their counts differ by at most one
    and the larger ones alternate along the row."""
    return [range(k * n_lanes // n_members, (k + 1) * n_lanes // n_members) for k in range(n_members)]


#: What a controller flying a whole-space pattern logs once when :func:`pattern_flown` falls back
#: (arguments: the pattern, the action set's name, the scenario's name).
FALLBACK_WARNING = ("the %s sweep: action set '%s' of scenario '%s' cannot fly south, so it cannot fly its passes "
                    "back and forth: flying the lawnmower's lanes")


def check_pattern(pattern: str) -> None:
    """ValueError naming :data:`SWEEP_PATTERNS` when ``pattern`` is not one."""
    if pattern not in SWEEP_PATTERNS:
        raise ValueError(f"unknown sweep pattern {pattern!r}: choose one of {', '.join(SWEEP_PATTERNS)}")


def pattern_flown(pattern: str, action_set: ActionSet) -> str:
    """The pattern :func:`plan_sweep` lays out for ``pattern`` with ``action_set``: ``herding``
    and ``drift`` need moves south (their passes go back and forth), so with a set that has none
    (``paper5``) it is ``coverage``. ValueError naming the patterns for an unknown one."""
    check_pattern(pattern)
    return pattern if pattern == "coverage" or can_fly(action_set, (0.0, -1.0, 0.0)) else "coverage"


def _toward_walls(points: list[np.ndarray], start: np.ndarray, speed: float, size: np.ndarray) -> list[np.ndarray]:
    """``points`` with y and z moved onto the step grid of a UAV starting at ``start`` (its start
    plus whole steps of ``speed``), each toward the wall it is nearer to; x to the nearest grid
    point. World units."""
    out = []
    for point in points:
        steps = (point - start) / speed
        near_low = point < size / 2.0
        snapped = np.where(near_low, np.floor(steps + 1e-6), np.ceil(steps - 1e-6))
        snapped[0] = np.round(steps[0])
        out.append(start + snapped * speed)
    return out


def _axis_legs(start: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
    """Waypoints from start to goal moving z, then x, then y (axis-aligned legs)."""
    a = np.array([start[0], start[1], goal[2]])
    b = np.array([goal[0], start[1], goal[2]])
    return [a, b, goal.astype(float)]


def _ns_lanes(geo: SweepGeometry, x_lo: float, x_hi: float, start: np.ndarray) -> list[np.ndarray]:
    """North-south boustrophedon of one strip: every layer, lanes alternating direction."""
    return _ns_lanes_at(geo, [x_lo + (j + 0.5) * (x_hi - x_lo) / geo.n_lanes for j in range(geo.n_lanes)], start)


def _ns_lanes_at(geo: SweepGeometry, xs: list[float], start: np.ndarray) -> list[np.ndarray]:
    """North-south boustrophedon over the lanes at ``xs`` (world x, west to east): every layer,
    lanes alternating direction, starting at the lane end nearer ``start``."""
    if abs(xs[-1] - start[0]) < abs(xs[0] - start[0]):
        xs = xs[::-1]
    y_a = min(geo.region_lo[1] + geo.end_slack, (geo.region_lo[1] + geo.region_hi[1]) / 2)
    y_b = max(geo.region_hi[1] - geo.end_slack, y_a)
    ends = (y_a, y_b) if abs(start[1] - y_a) <= abs(start[1] - y_b) else (y_b, y_a)
    points, north = [], 0
    for k, z in enumerate(geo.altitudes):
        for x in (xs if k % 2 == 0 else xs[::-1]):
            first, last = ends if north % 2 == 0 else ends[::-1]
            points += [np.array([x, first, z]), np.array([x, last, z])]
            north += 1
    return points


def _north_rows(geo: SweepGeometry, x_lo: float, x_hi: float, start: np.ndarray) -> list[np.ndarray]:
    """North-only sweep of one strip: east-west rows stepping north, every layer per row."""
    x_mid = (x_lo + x_hi) / 2
    if geo.n_lanes == 1 and len(geo.altitudes) == 1:  # a single lane flies straight north
        y_a = max(min(geo.region_lo[1] + geo.end_slack, (geo.region_lo[1] + geo.region_hi[1]) / 2), start[1])
        y_b = max(geo.region_hi[1] - geo.end_slack, y_a)
        z = geo.altitudes[0]
        return [np.array([x_mid, y_a, z]), np.array([x_mid, y_b, z])]
    slack_x = min(geo.end_slack, (x_hi - x_lo) / 2)
    x_ends = [x_lo + slack_x, x_hi - slack_x]
    if abs(start[0] - x_ends[1]) < abs(start[0] - x_ends[0]):
        x_ends = x_ends[::-1]
    length = geo.region_hi[1] - geo.region_lo[1]
    points, east = [], 0
    for i in range(geo.n_lanes):
        y = max(geo.region_lo[1] + (i + 0.5) * length / geo.n_lanes, start[1])
        for z in (geo.altitudes if i % 2 == 0 else geo.altitudes[::-1]):
            a, b = x_ends if east % 2 == 0 else x_ends[::-1]
            points += [np.array([a, y, z]), np.array([b, y, z])]
            east += 1
    return points


def with_transits(start: np.ndarray, lane_points: list[np.ndarray]) -> list[np.ndarray]:
    """Insert axis-aligned transit waypoints before and between lane points."""
    out: list[np.ndarray] = []
    here = start
    for point in lane_points:
        for leg in _axis_legs(here, point):
            if not out or np.abs(leg - out[-1]).max() > 1e-9:
                out.append(leg)
        here = point
    if np.abs(out[0] - start).max() <= 1e-9 and len(out) > 1:
        out = out[1:]
    return out


def plan_sweep(scenario: Scenario, action_set: ActionSet, margin: float | None = None,
               miss_prob: float = 1e-3, starts: np.ndarray | None = None,
               members: np.ndarray | None = None, pattern: str = "coverage") -> SweepPlan:
    """Each UAV's looping waypoint list (see :class:`SweepPlan` and the module docstring).

    ``pattern``: one of :data:`SWEEP_PATTERNS`; ``herding`` and ``drift`` ignore ``margin`` and
    ``miss_prob`` (they lay their lanes over the whole space, walls included); ``pooled`` deals
    lanes laid out over the whole region's width; with an action set that cannot fly south
    (``paper5``), which cannot fly their passes back and forth, the three are the coverage plan
    (:func:`pattern_flown` says which).

    After its sweep a UAV that can fly south flies it back in reverse (and so on); a north-only
    UAV patrols east-west along its last row.

    ``starts`` (U,3) world units: where the UAVs are (default the scenario's starts);
    ``members`` (U,) bool: the UAVs that share the region (default all). The region is split
    into one strip per member, in the order of their x; a non-member's plan is to stay where
    it is (one waypoint, its start). Re-planning over the surviving UAVs of a team that lost a
    peer is ``plan_sweep(..., starts=positions_now, members=survivors)``.
    """
    starts = np.asarray(scenario.uav.starts if starts is None else starts, float)
    members = np.ones(scenario.n_uav, bool) if members is None else np.asarray(members, bool)
    n_members = max(int(members.sum()), 1)
    pattern = pattern_flown(pattern, action_set)
    lane_xs: list[float] = []
    if pattern == "coverage":
        geo = choose_geometry(scenario, action_set, margin, miss_prob, n_strips=n_members)
    elif pattern == "pooled":
        geo, lane_xs = choose_pooled_geometry(scenario, action_set, margin, miss_prob, n_members)
    else:
        geo = choose_whole_space_geometry(scenario, action_set, n_strips=n_members, pattern=pattern)
    whole_space = pattern in ("herding", "drift")
    on_grid = whole_space and action_set.is_discrete
    size = np.asarray(scenario.space.size, float)
    order = [int(u) for u in np.argsort(starts[:, 0], kind="stable") if members[u]]
    width = (geo.region_hi[0] - geo.region_lo[0]) / n_members
    plans: list[list[np.ndarray]] = [[starts[u].copy()] for u in range(scenario.n_uav)]
    wraps = np.zeros(scenario.n_uav, np.int64)
    cycle_end = np.ones(scenario.n_uav, np.int64)
    lane_geo = geo
    if whole_space and (geo.n_lanes * len(geo.altitudes)) % 2:  # an even number of passes per cycle
        lane_geo = dataclasses.replace(geo, altitudes=geo.altitudes * 2)
    deal = dealt_lanes(geo.n_lanes, n_members) if pattern == "pooled" else []
    for strip, u in enumerate(order):
        x_lo = geo.region_lo[0] + strip * width
        if pattern == "pooled":
            lanes = _ns_lanes_at(lane_geo, [lane_xs[j] for j in deal[strip]], starts[u])
        else:
            lanes = (_north_rows if geo.north_only else _ns_lanes)(lane_geo, x_lo, x_lo + width, starts[u])
        if on_grid:
            lanes = _toward_walls(lanes, starts[u], scenario.uav.speed, size)
        sweep = with_transits(starts[u], lanes)
        if np.abs(sweep[0] - lanes[0]).max() > 1e-9 and np.abs(starts[u] - lanes[0]).max() <= 1e-9:
            sweep = [lanes[0].copy()] + sweep  # it starts on its first lane point: keep it, the loop returns there
        cycle_end[u] = len(sweep)
        if geo.north_only:
            last = sweep[-1]
            loop = [np.array([x_lo + width * f, last[1], last[2]]) for f in (0.25, 0.75)]
            wraps[u] = len(sweep)
            sweep = sweep + loop
        else:
            first = next(i for i, w in enumerate(sweep) if np.abs(w - lanes[0]).max() <= 1e-9)
            wraps[u] = first + 1
            if whole_space:  # the layers in turn, pass after pass: back to the first lane point
                sweep = sweep + with_transits(sweep[-1], [lanes[0]])
            else:  # fly the lanes back in reverse, then forward again from the first lane point
                sweep = sweep + sweep[-2:first - 1 if first else None:-1]
        plans[u] = sweep
    count = np.array([len(p) for p in plans], np.int64)
    waypoints = np.zeros((scenario.n_uav, int(count.max()), 3))
    for u, plan in enumerate(plans):
        waypoints[u, : len(plan)] = plan
        waypoints[u, len(plan):] = plan[-1]
    return SweepPlan(waypoints=waypoints, count=count, wrap_to=wraps, geometry=geo, cycle_end=cycle_end)
