"""A top-down ASCII picture of a swarm's world and a table of its UAVs (for ``swarmsearch view``).

Map: north up, east right, the scenario box (or, when it is not known, the box the world's
content spans) scaled to ``width`` x ``height`` characters; a thing exactly on the box's far
edge (north or east equal to the extent) is drawn in the last row or column, not dropped.
``#`` obstacle (its footprint), ``T`` target not found yet, ``*`` found target, ``0``-``9``
then ``a``-``z`` the UAVs (a UAV covers what is under it). Positions come from the world
truth (local NED metres).
"""

from __future__ import annotations

import math

from sitl_bridge.swarm.watch import SwarmSnapshot

UAV_GLYPHS = "0123456789abcdefghijklmnopqrstuvwxyz"


def _extent_m(snapshot: SwarmSnapshot) -> tuple[float, float]:
    """(east, north) metres that hold everything in the world message, rounded up to 10 m."""
    world = snapshot.world
    east = north = 10.0
    if world is not None:
        things = [(v.pos_ned_m, 0.0) for v in world.vehicles] + [(t.pos_ned_m, 0.0) for t in world.targets]
        for pos, r in things + [(o.pos_ned_m, o.radius_m) for o in world.obstacles]:
            north, east = max(north, pos[0] + r), max(east, pos[1] + r)
    return math.ceil(east / 10.0) * 10.0, math.ceil(north / 10.0) * 10.0


def render_map(snapshot: SwarmSnapshot, space_m: tuple[float, float] | None = None, width: int = 60,
               height: int = 30) -> list[str]:
    """The map as ``height + 2`` lines (with a border). space_m: (east, north) metres of the box."""
    east_m, north_m = space_m or _extent_m(snapshot)
    grid = [[" "] * width for _ in range(height)]
    sx, sy = width / east_m, height / north_m

    def cell(n: float, e: float) -> tuple[int, int] | None:
        """(row, col) of a point inside the box, edges included; None outside it."""
        if not (0.0 <= e <= east_m and 0.0 <= n <= north_m):
            return None
        col, row = min(int(e * sx), width - 1), height - 1 - min(int(n * sy), height - 1)
        return row, col

    world = snapshot.world
    if world is not None:
        for o in world.obstacles:
            n0, e0, r = o.pos_ned_m[0], o.pos_ned_m[1], o.radius_m
            for row in range(height):
                for col in range(width):
                    n, e = (height - row - 0.5) / sy, (col + 0.5) / sx
                    if (n - n0) ** 2 + (e - e0) ** 2 <= r * r:
                        grid[row][col] = "#"
            at = cell(n0, e0)
            if at is not None:
                grid[at[0]][at[1]] = "#"
        for t in world.targets:
            at = cell(t.pos_ned_m[0], t.pos_ned_m[1])
            if at is not None:
                grid[at[0]][at[1]] = "*" if t.found else "T"
        for v in world.vehicles:
            at = cell(v.pos_ned_m[0], v.pos_ned_m[1])
            if at is not None:
                grid[at[0]][at[1]] = UAV_GLYPHS[v.uav % len(UAV_GLYPHS)]
    border = "+" + "-" * width + "+"
    return [border, *("|" + "".join(row) + "|" for row in grid), border]


def render_table(snapshot: SwarmSnapshot) -> list[str]:
    """One line per UAV: status and knowledge (team message), position and speed (truth)."""
    world = snapshot.world
    truth = {v.uav: v for v in world.vehicles} if world is not None else {}
    uavs = sorted(set(truth) | set(snapshot.team))
    lines = [f"{'uav':>3} {'status':<10} {'east m':>7} {'north m':>7} {'up m':>6} {'m/s':>5} {'knows':>5}"]
    for i in uavs:
        team, v = snapshot.team.get(i), truth.get(i)
        status = team.status if team is not None else "(silent)"
        known = str(len(team.targets_found)) if team is not None else "-"
        if v is not None:
            speed = math.sqrt(sum(c * c for c in v.vel_ned_m_s))
            where = f"{v.pos_ned_m[1]:7.1f} {v.pos_ned_m[0]:7.1f} {-v.pos_ned_m[2]:6.1f} {speed:5.1f}"
        else:
            where = f"{'-':>7} {'-':>7} {'-':>6} {'-':>5}"
        lines.append(f"{i:>3} {status:<10} {where} {known:>5}")
    return lines


def render_frame(snapshot: SwarmSnapshot, swarm_id: str, space_m: tuple[float, float] | None = None,
                 width: int = 60, height: int = 30) -> str:
    """Headline, map and table as one string."""
    world = snapshot.world
    if world is None:
        head = f"swarm {swarm_id}: no world truth yet ({snapshot.teams_seen} team messages)"
    else:
        found = sum(t.found for t in world.targets)
        head = (f"swarm {swarm_id}: targets found {found}/{len(world.targets)}, {len(world.vehicles)} UAVs, "
                f"{len(world.obstacles)} obstacles, stamp {world.stamp_s:.1f}")
    legend = "# obstacle   T target   * found target   0-9a-z UAVs   (north up)"
    return "\n".join([head, *render_map(snapshot, space_m, width, height), legend, *render_table(snapshot)])
