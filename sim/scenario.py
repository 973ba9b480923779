"""Scenarios: TOML files loaded into frozen, validated dataclasses.

A scenario is data: the search space, the UAV team, obstacles, targets, sensing, the
episode limits and every reward constant of the paper (equations 10-19, Table 1). Files
live in ``sim/scenarios/*.toml`` and ship as package data; ``load_scenario`` takes either a
shipped name (``"paper"``) or a path to a TOML file.

Frames and units: world coordinates are x east, y north, z up, in *world units* with the
origin at a corner of the space, so a valid position satisfies ``0 <= p < size``.
Speeds are world units per step; ``step_s`` gives the seconds a step lasts and
``meters_per_unit`` the metres a unit measures (used by the MAVLink side only).

Every unknown key or out-of-range value raises :class:`ScenarioError` naming the file and
the dotted key (``obstacles[1].radius``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from sim.actions import ACTION_SETS
from sim.motion_codes import OBSTACLE_MOTIONS, TARGET_MOTIONS
from sim.scenario_reader import ScenarioError, TableReader

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

LAYOUTS = ("fixed", "random")


@dataclass(frozen=True)
class Space:
    """The search volume.

    size: (3,) world units, x east, y north, z up; positions lie in [0, size).
    cell_size: edge of a visit-grid cell in world units (the paper's ``n_p`` counts visits
    per cell).
    """

    size: tuple[float, float, float]
    meters_per_unit: float
    step_s: float
    cell_size: float

    @property
    def grid_shape(self) -> tuple[int, int, int]:
        """Visit-grid shape (gx, gy, gz): ceil(size / cell_size) per axis."""
        return tuple(math.ceil(s / self.cell_size - 1e-9) for s in self.size)  # type: ignore[return-value]


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the world frame for MAVLink: world (0, 0, 0) sits at this point."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class UavTeam:
    """The searching UAVs (S-UAVs).

    starts: (n_uav, 3) start positions, world units.
    speed: |V|, world units per step (Table 1: 0.2).
    radar_range: radius within which obstacles and targets are sensed, world units.
    avoid_distance: d_s of eq. 13, distance to an obstacle surface that triggers the reflex.
    separation: UAV-UAV distance (centres) at or below which two UAVs collide.
    peer_reflex: also apply the reflex of eq. 14 to other UAVs (see :mod:`sim.world`, step
        2b): a move that would bring the UAV within ``separation + avoid_distance`` of
        another UAV's proposed position, and closer to it than now, is reversed.
    """

    starts: tuple[tuple[float, float, float], ...]
    speed: float
    action_set: str
    radar_range: float
    avoid_distance: float
    separation: float
    peer_reflex: bool = False

    @property
    def count(self) -> int:
        return len(self.starts)


@dataclass(frozen=True)
class Sensing:
    """Radar model: Gaussian position/velocity noise (world units, per step) and the
    per-step probability that an object in range is detected."""

    position_noise_sigma: float
    velocity_noise_sigma: float
    obstacle_detection_prob: float
    target_detection_prob: float


@dataclass(frozen=True)
class Episode:
    """time_limit_steps is the paper's T: success means all targets found by step T, and
    each step past T costs r6 (eq. 17-18). max_steps truncates the episode (>= T)."""

    time_limit_steps: int
    max_steps: int


@dataclass(frozen=True)
class Reward:
    """Constants of equations 10-19 (Table 1). delta = (delta1..delta5) weights r_f, r_s,
    r_c, r_o and r_T in eq. 19."""

    r0: float
    r1: float
    r2: float
    r3: float
    r4: float
    r5: float
    r6: float
    delta: tuple[float, float, float, float, float]


@dataclass(frozen=True)
class Training:
    """Algorithm-1 settings the paper gives: initial epsilon and the discount gamma (the
    paper's eta = 0.99 read as gamma, since it names no other)."""

    epsilon: float
    gamma: float


@dataclass(frozen=True)
class ObstacleSpec:
    """A spherical obstacle.

    motion: static | bounce (constant ``velocity`` reflected at the space bounds) | patrol
    (back and forth between ``waypoints[0]`` and ``waypoints[1]`` at ``speed``) |
    random_walk (heading perturbed by ``turn_sigma_rad`` each step at ``speed``, reflected
    at the bounds). Speeds are world units per step.
    """

    position: tuple[float, float, float]
    radius: float
    motion: str = "static"
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    waypoints: tuple[tuple[float, float, float], ...] = ()
    speed: float = 0.0
    turn_sigma_rad: float = 0.3


@dataclass(frozen=True)
class TargetSpec:
    """A hostile drone to find. motion: static | bounce | random_walk (as obstacles) | evasive
    (:mod:`sim.evasion`: it senses the UAVs within ``sense_range`` world units and flies away
    at ``flee_speed_frac`` times the UAV speed, at most 1; otherwise it wanders as a random
    walk at ``speed``, at most the UAV speed)."""

    position: tuple[float, float, float]
    motion: str = "static"
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float = 0.0
    turn_sigma_rad: float = 0.3
    sense_range: float = dataclasses.field(default=0.0, repr=False)
    flee_speed_frac: float = dataclasses.field(default=0.8, repr=False)


@dataclass(frozen=True)
class RandomLayout:
    """How a ``layout = "random"`` scenario places targets and obstacles each episode.

    Positions are uniform in the space shrunk by ``margin`` on every side, rejected while
    closer than ``clearance`` (plus radii) to a UAV start or to each other. The first
    ``n_moving_obstacles`` obstacles move with ``moving_obstacle_motion`` at
    ``moving_obstacle_speed``. Targets move with ``target_motion`` at ``target_speed`` world
    units per step, given in the file either as ``target_speed`` or as ``target_speed_frac``, a
    fraction of the UAV speed (kept here as given; ``target_speed`` then holds the product);
    random walkers turn by ``target_turn_sigma_rad`` per step (see :mod:`sim.motion`). Evasive
    targets sense UAVs within ``target_sense_range`` and flee at ``target_flee_speed_frac`` times
    the UAV speed (:class:`TargetSpec`).

    Fields added after the shipped policies were trained are ``repr=False``: the scenario's
    sha256 covers them only when they differ from their defaults (:func:`scenario_digest`).
    """

    n_targets: int
    n_obstacles: int
    n_moving_obstacles: int
    obstacle_radius_range: tuple[float, float]
    moving_obstacle_motion: str
    moving_obstacle_speed: float
    target_motion: str
    target_speed: float
    margin: float
    clearance: float
    target_turn_sigma_rad: float = dataclasses.field(default=0.3, repr=False)
    target_speed_frac: float | None = dataclasses.field(default=None, repr=False)
    target_sense_range: float = dataclasses.field(default=0.0, repr=False)
    target_flee_speed_frac: float = dataclasses.field(default=0.8, repr=False)


@dataclass(frozen=True)
class Attrition:
    """Planned UAV failures (``[attrition]``, issue 12; :mod:`sim.attrition`).

    Each episode ``n_failures`` distinct UAVs, drawn at random (seeded), fail each at a step
    drawn uniformly from the integers in ``window_frac`` (fractions of T, ``time_limit_steps``,
    both ends included after rounding inward). A failed UAV lands in place: it never moves
    again and counts neither as a collision nor as a searcher. With ``n_failures_max`` each
    episode first draws how many fail, uniformly from ``n_failures`` to ``n_failures_max``
    (both included); with ``window_frac = [0, 0]`` they fail before the first step, so the
    episodes' teams have every size from ``U - n_failures_max`` to ``U - n_failures``
    (training one policy for several team sizes, ``sim/scenarios/large-teams.toml``).
    """

    n_failures: int = 2
    window_frac: tuple[float, float] = (0.2, 0.6)
    n_failures_max: int | None = dataclasses.field(default=None, repr=False)

    @property
    def max_failures(self) -> int:
        """The most UAVs that fail in one episode."""
        return self.n_failures if self.n_failures_max is None else self.n_failures_max

    def window_steps(self, time_limit_steps: int) -> tuple[int, int]:
        """The first and last step (both included) at which a failure may happen."""
        lo, hi = self.window_frac
        return math.ceil(lo * time_limit_steps - 1e-9), math.floor(hi * time_limit_steps + 1e-9)


@dataclass(frozen=True)
class Comm:
    """Limited radio (``[comm]``, issue 12; :mod:`sim.comm`): team messages reach a peer within
    ``range`` world units (None: any distance), each is lost with probability ``drop_prob``
    and arrives ``delay_steps`` steps late. Each UAV then keeps its own team map."""

    range: float | None = None
    drop_prob: float = 0.0
    delay_steps: int = 0


@dataclass(frozen=True)
class Scenario:
    """A whole scenario. ``obstacles``/``targets`` hold the fixed layout (``layout =
    "fixed"``); a random layout draws them from ``random_layout`` at each reset. ``attrition``
    (None: no UAV fails) plans UAV failures."""

    name: str
    description: str
    space: Space
    home: Home
    uav: UavTeam
    sensing: Sensing
    episode: Episode
    reward: Reward
    training: Training
    layout: str
    obstacles: tuple[ObstacleSpec, ...]
    targets: tuple[TargetSpec, ...]
    random_layout: RandomLayout | None
    source: str
    sha256: str
    attrition: Attrition | None = dataclasses.field(default=None, repr=False)
    comm: Comm | None = dataclasses.field(default=None, repr=False)

    @property
    def n_uav(self) -> int:
        return self.uav.count

    @property
    def n_targets(self) -> int:
        if self.layout == "random":
            assert self.random_layout is not None
            return self.random_layout.n_targets
        return len(self.targets)

    @property
    def n_obstacles(self) -> int:
        if self.layout == "random":
            assert self.random_layout is not None
            return self.random_layout.n_obstacles
        return len(self.obstacles)

    @property
    def speed_m_s(self) -> float:
        """Full UAV speed in metres per second."""
        return self.uav.speed * self.space.meters_per_unit / self.space.step_s


# ----------------------------------------------------------------------------- parsing


def _inside(reader: TableReader, name: str, point: Sequence[float], size: Sequence[float]) -> None:
    if not all(0.0 <= p <= s for p, s in zip(point, size, strict=True)):
        raise reader.fail(name, f"{tuple(point)} lies outside the space {tuple(size)}")


def _parse_space(r: TableReader) -> Space:
    size = r.vector("size", 3)
    if min(size) <= 0:
        raise r.fail("size", f"must be positive on every axis, got {size}")
    space = Space(
        size=size,  # type: ignore[arg-type]
        meters_per_unit=r.number("meters_per_unit", lo=0.0, lo_open=True),
        step_s=r.number("step_s", lo=0.0, lo_open=True),
        cell_size=r.number("cell_size", lo=0.0, lo_open=True),
    )
    r.done()
    return space


def _parse_home(r: TableReader) -> Home:
    home = Home(
        lat_deg=r.number("lat_deg", lo=-90.0, hi=90.0),
        lon_deg=r.number("lon_deg", lo=-180.0, hi=180.0),
        alt_m=r.number("alt_m", lo=-500.0, hi=9000.0),
    )
    r.done()
    return home


def _parse_uav(r: TableReader, size: Sequence[float]) -> UavTeam:
    starts_raw = r.raw("starts")
    if not isinstance(starts_raw, list) or not starts_raw:
        raise r.fail("starts", "must be a non-empty list of [x, y, z] positions")
    starts = []
    for i, start in enumerate(starts_raw):
        sub = TableReader({"p": start}, r.key(f"starts[{i}]"), r.source)
        point = sub.vector("p", 3)
        if not all(0.0 <= p < s for p, s in zip(point, size, strict=True)):
            raise r.fail(f"starts[{i}]", f"{point} lies outside the space {tuple(size)}")
        starts.append(point)
    team = UavTeam(
        starts=tuple(starts),  # type: ignore[arg-type]
        speed=r.number("speed", lo=0.0, lo_open=True),
        action_set=r.string("action_set", choices=tuple(ACTION_SETS)),
        radar_range=r.number("radar_range", lo=0.0, lo_open=True),
        avoid_distance=r.number("avoid_distance", lo=0.0),
        separation=r.number("separation", lo=0.0),
        peer_reflex=r.boolean("peer_reflex", False),
    )
    r.done()
    return team


def _parse_sensing(r: TableReader) -> Sensing:
    sensing = Sensing(
        position_noise_sigma=r.number("position_noise_sigma", 0.0, lo=0.0),
        velocity_noise_sigma=r.number("velocity_noise_sigma", 0.0, lo=0.0),
        obstacle_detection_prob=r.number("obstacle_detection_prob", 1.0, lo=0.0, hi=1.0),
        target_detection_prob=r.number("target_detection_prob", 1.0, lo=0.0, hi=1.0),
    )
    r.done()
    return sensing


def _parse_episode(r: TableReader) -> Episode:
    limit = r.integer("time_limit_steps", lo=1)
    max_steps = r.integer("max_steps", limit, lo=1)
    if max_steps < limit:
        raise r.fail("max_steps", f"must be >= time_limit_steps ({limit}), got {max_steps}")
    r.done()
    return Episode(time_limit_steps=limit, max_steps=max_steps)


def _parse_reward(r: TableReader) -> Reward:
    delta = r.vector("delta", 5)
    if min(delta) < 0 or abs(sum(delta) - 1.0) > 1e-6:
        raise r.fail("delta", f"must be five non-negative weights summing to 1 (eq. 19), got {delta}")
    reward = Reward(
        r0=r.number("r0"), r1=r.number("r1"), r2=r.number("r2"), r3=r.number("r3"),
        r4=r.number("r4"), r5=r.number("r5"), r6=r.number("r6"),
        delta=delta,  # type: ignore[arg-type]
    )
    r.done()
    return reward


def _parse_training(r: TableReader) -> Training:
    training = Training(
        epsilon=r.number("epsilon", lo=0.0, hi=1.0),
        gamma=r.number("gamma", lo=0.0, hi=1.0),
    )
    r.done()
    return training


def _parse_obstacle(r: TableReader, size: Sequence[float]) -> ObstacleSpec:
    position = r.vector("position", 3)
    _inside(r, "position", position, size)
    motion = r.string("motion", "static", choices=OBSTACLE_MOTIONS)
    waypoints: tuple[tuple[float, ...], ...] = ()
    if motion == "patrol":
        raw = r.raw("waypoints")
        if not isinstance(raw, list) or len(raw) != 2:
            raise r.fail("waypoints", "must be two [x, y, z] points for a patrol")
        pts = []
        for i, point in enumerate(raw):
            sub = TableReader({"p": point}, r.key(f"waypoints[{i}]"), r.source)
            pts.append(sub.vector("p", 3))
            _inside(r, f"waypoints[{i}]", pts[-1], size)
        waypoints = tuple(pts)
    spec = ObstacleSpec(
        position=position,  # type: ignore[arg-type]
        radius=r.number("radius", lo=0.0, lo_open=True),
        motion=motion,
        velocity=r.vector("velocity", 3, (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
        waypoints=waypoints,  # type: ignore[arg-type]
        speed=r.number("speed", 0.0, lo=0.0),
        turn_sigma_rad=r.number("turn_sigma_rad", 0.3, lo=0.0),
    )
    if motion in ("patrol", "random_walk") and spec.speed <= 0:
        raise r.fail("speed", f"must be > 0 for motion '{motion}'")
    r.done()
    return spec


def _parse_target(r: TableReader, size: Sequence[float], uav_speed: float) -> TargetSpec:
    position = r.vector("position", 3)
    _inside(r, "position", position, size)
    motion = r.string("motion", "static", choices=TARGET_MOTIONS)
    velocity = r.vector("velocity", 3, (0.0, 0.0, 0.0))
    speed = r.number("speed", 0.0, lo=0.0)
    turn_sigma_rad = r.number("turn_sigma_rad", 0.3, lo=0.0)
    # read last: a missing required key is reported as a typo of a key not read yet (TableReader.raw)
    sense_range, flee_speed_frac = _parse_evasion(r, motion, "sense_range", "flee_speed_frac")
    spec = TargetSpec(
        position=position,  # type: ignore[arg-type]
        motion=motion,
        velocity=velocity,  # type: ignore[arg-type]
        speed=speed,
        turn_sigma_rad=turn_sigma_rad,
        sense_range=sense_range,
        flee_speed_frac=flee_speed_frac,
    )
    if spec.motion in ("random_walk", "evasive") and spec.speed <= 0:
        raise r.fail("speed", f"must be > 0 for motion '{spec.motion}'")
    if spec.motion == "evasive" and spec.speed > uav_speed:
        raise r.fail("speed", f"must be <= the UAV speed ({uav_speed}) for an evasive target, got {spec.speed}")
    r.done()
    return spec


def _parse_evasion(r: TableReader, motion: str, range_key: str, frac_key: str) -> tuple[float, float]:
    """(sense range, flee speed fraction) of evasive targets; the keys only go with them."""
    if motion != "evasive":
        for key in (range_key, frac_key):
            if r.has(key):
                raise r.fail(key, f"only applies to evasive targets (motion is '{motion}')")
        return 0.0, 0.8
    flee_speed_frac = r.number(frac_key, 0.8, lo=0.0, lo_open=True)
    sense_range = r.number(range_key, lo=0.0, lo_open=True)
    if flee_speed_frac > 1.0:
        raise r.fail(frac_key, f"must be <= 1 (evasive targets fly at most at the UAV speed), got {flee_speed_frac}")
    return sense_range, flee_speed_frac


def _parse_target_speed(r: TableReader, uav_speed: float) -> tuple[float, float | None]:
    """(target_speed, target_speed_frac) from one of ``target_speed`` (world units per step) or
    ``target_speed_frac`` (a fraction of the UAV speed)."""
    if r.has("target_speed") and r.has("target_speed_frac"):
        raise r.fail("target_speed_frac", "and 'target_speed' both set the target speed: give one of them")
    if r.has("target_speed_frac"):
        frac = r.number("target_speed_frac", lo=0.0)
        return frac * uav_speed, frac
    return r.number("target_speed", 0.0, lo=0.0), None


def _parse_random_layout(r: TableReader, uav_speed: float) -> RandomLayout:
    radius_range = r.vector("obstacle_radius_range", 2)
    if not 0 < radius_range[0] <= radius_range[1]:
        raise r.fail("obstacle_radius_range", f"must be 0 < low <= high, got {radius_range}")
    n_obstacles = r.integer("n_obstacles", lo=0)
    target_speed, target_speed_frac = _parse_target_speed(r, uav_speed)
    layout = RandomLayout(
        n_targets=r.integer("n_targets", lo=1),
        n_obstacles=n_obstacles,
        n_moving_obstacles=r.integer("n_moving_obstacles", 0, lo=0),
        obstacle_radius_range=radius_range,  # type: ignore[arg-type]
        moving_obstacle_motion=r.string("moving_obstacle_motion", "random_walk",
                                        choices=("bounce", "random_walk")),
        moving_obstacle_speed=r.number("moving_obstacle_speed", 0.0, lo=0.0),
        target_motion=r.string("target_motion", "static", choices=TARGET_MOTIONS),
        target_speed=target_speed,
        margin=r.number("margin", 0.5, lo=0.0),
        clearance=r.number("clearance", 0.5, lo=0.0),
        target_turn_sigma_rad=r.number("target_turn_sigma_rad", 0.3, lo=0.0),
        target_speed_frac=target_speed_frac,
    )
    # Read last: a missing required key is reported as a typo of a key not read yet (TableReader.raw).
    sense_range, flee_speed_frac = _parse_evasion(r, layout.target_motion, "target_sense_range",
                                                  "target_flee_speed_frac")
    layout = dataclasses.replace(layout, target_sense_range=sense_range, target_flee_speed_frac=flee_speed_frac)
    if layout.n_moving_obstacles > n_obstacles:
        raise r.fail("n_moving_obstacles", f"must be <= n_obstacles ({n_obstacles})")
    if layout.n_moving_obstacles and layout.moving_obstacle_speed <= 0:
        raise r.fail("moving_obstacle_speed", "must be > 0 when obstacles move")
    speed_key = "target_speed_frac" if target_speed_frac is not None else "target_speed"
    if layout.target_motion != "static" and layout.target_speed <= 0:
        raise r.fail(speed_key, "must be > 0 when targets move")
    if layout.target_motion == "evasive" and layout.target_speed > uav_speed:
        raise r.fail(speed_key, f"must not exceed the UAV speed ({uav_speed}) for evasive targets, "
                                f"got {layout.target_speed:g} units/step")
    r.done()
    return layout


def _parse_attrition(r: TableReader, n_uav: int, time_limit_steps: int) -> Attrition:
    n_failures = r.integer("n_failures", 2, lo=0)
    if n_failures >= n_uav:
        raise r.fail("n_failures", f"must be below the team size ({n_uav}): someone must search, got {n_failures}")
    n_failures_max = r.integer("n_failures_max", lo=0) if r.has("n_failures_max") else None
    if n_failures_max is not None and not n_failures <= n_failures_max < n_uav:
        raise r.fail("n_failures_max", f"must be from n_failures ({n_failures}) to below the team size ({n_uav}), "
                                       f"got {n_failures_max}")
    window = r.vector("window_frac", 2, (0.2, 0.6))
    if not 0.0 <= window[0] <= window[1] <= 1.0:
        raise r.fail("window_frac", f"must be 0 <= start <= end <= 1 (fractions of T = {time_limit_steps} steps, "
                                    f"the failures happen inside [0, T]), got {list(window)}")
    attrition = Attrition(n_failures=n_failures, window_frac=window,  # type: ignore[arg-type]
                          n_failures_max=n_failures_max)
    first, last = attrition.window_steps(time_limit_steps)
    if first > last:
        raise r.fail("window_frac", f"holds no whole step of T = {time_limit_steps}: widen it")
    r.done()
    return attrition


def _parse_comm(r: TableReader) -> Comm:
    comm = Comm(
        range=r.number("range", lo=0.0) if r.has("range") else None,
        drop_prob=r.number("drop_prob", 0.0, lo=0.0, hi=1.0),
        delay_steps=r.integer("delay_steps", 0, lo=0),
    )
    r.done()
    return comm


def parse_scenario(data: Mapping[str, Any], source: str) -> Scenario:
    """Validate a decoded TOML document and build a :class:`Scenario`.

    ``source`` names the file in error messages. The sha256 is taken over the canonical
    dataclass content, so two files that mean the same scenario hash the same.
    """
    r = TableReader(data, "", source)
    name = r.string("name")
    description = r.string("description", "")
    space = _parse_space(r.table("space"))
    home = _parse_home(r.table("home"))
    uav = _parse_uav(r.table("uav"), space.size)
    sensing = _parse_sensing(r.table("sensing") if r.has("sensing") else TableReader({}, "sensing", source))
    episode = _parse_episode(r.table("episode"))
    reward = _parse_reward(r.table("reward"))
    training = _parse_training(r.table("training"))
    layout = r.string("layout", "fixed", choices=LAYOUTS)
    obstacles = tuple(_parse_obstacle(o, space.size) for o in r.table_list("obstacles", []))
    targets = tuple(_parse_target(t, space.size, uav.speed) for t in r.table_list("targets", []))
    random_layout = None
    if layout == "random":
        random_layout = _parse_random_layout(r.table("random_layout"), uav.speed)
    else:
        if r.has("random_layout"):
            raise r.fail("random_layout", "is only allowed with layout = \"random\"")
        if not targets:
            raise r.fail("targets", "must list at least one target for a fixed layout")
    attrition = _parse_attrition(r.table("attrition"), uav.count, episode.time_limit_steps) \
        if r.has("attrition") else None
    comm = _parse_comm(r.table("comm")) if r.has("comm") else None
    r.done()
    scenario = Scenario(
        name=name, description=description, space=space, home=home, uav=uav, sensing=sensing,
        episode=episode, reward=reward, training=training, layout=layout, obstacles=obstacles,
        targets=targets, random_layout=random_layout, source=source, sha256="", attrition=attrition,
        comm=comm,
    )
    return dataclasses.replace(scenario, sha256=scenario_digest(scenario))


def scenario_digest(scenario: Scenario) -> str:
    """sha256 (hex) of what a scenario means, whatever file it came from: the repr of its
    dataclasses (``source`` and ``sha256`` left out), then each ``repr=False`` field (those
    added after the shipped policies were trained) that differs from its default, by dotted
    path. A scenario that uses none of them hashes as it did before they existed."""
    text = repr(dataclasses.replace(scenario, source="", sha256=""))
    extensions = _extension_fields(scenario, "")
    if extensions:
        text += "|" + ";".join(extensions)
    return hashlib.sha256(text.encode()).hexdigest()


def _extension_fields(value: Any, path: str) -> list[str]:
    """``path=repr`` of the non-default ``repr=False`` fields inside ``value``, depth first."""
    found: list[str] = []
    if isinstance(value, tuple):
        for i, item in enumerate(value):
            found += _extension_fields(item, f"{path}[{i}]")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            item = getattr(value, f.name)
            if not f.repr:
                default = f.default if f.default is not dataclasses.MISSING else (
                    f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
                if item != default:
                    found.append(f"{path}.{f.name}={item!r}")
                    found += _extension_fields(item, f"{path}.{f.name}")  # its own later fields
            else:
                found += _extension_fields(item, f"{path}.{f.name}")
    return found


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``sim/scenarios``."""
    folder = resources.files("sim") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def scenario_text(name_or_path: str | Path) -> tuple[str, str]:
    """Return (toml_text, source) for a shipped scenario name or a file path."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise ScenarioError(f"{candidate}: no such scenario file")
        return candidate.read_text(encoding="utf-8"), str(candidate)
    name = str(name_or_path)
    resource = resources.files("sim") / "scenarios" / f"{name}.toml"
    if not resource.is_file():
        raise ScenarioError(f"unknown scenario '{name}': shipped scenarios are {scenario_names()}, "
                            "or give a path to a .toml file")
    return resource.read_text(encoding="utf-8"), f"sim/scenarios/{name}.toml"


def team_row_starts(scenario_data: Mapping[str, Any], n_uav: int, source: str) -> list[list[float]]:
    """``n_uav`` start positions (world units) in the scenario's starting row: the y and z of its
    first start, x spread evenly over the space, ``x_i = (i + 1/2) * size_x / n_uav``.

    For ``large`` and its dynamic worlds (8 starts at x = 2.5, 7.5, ..., 37.5) this is the shipped
    row itself at 8, so a team of any size starts the way the scenario's own team does.
    """
    if n_uav < 1:
        raise ScenarioError(f"{source}: a team needs at least 1 UAV, got {n_uav}")
    try:
        size_x = float(scenario_data["space"]["size"][0])
        _, y, z = (float(v) for v in scenario_data["uav"]["starts"][0])
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: space.size and uav.starts[0] are needed to lay out a team "
                            f"of {n_uav} ({exc})") from exc
    return [[(i + 0.5) * size_x / n_uav, y, z] for i in range(n_uav)]


def team_layout_name(name: str | Path) -> tuple[str, int] | None:
    """``"swarm32-64uav"`` -> ``("swarm32", 64)``: the name :func:`load_scenario` gives a shipped
    scenario laid out for another team size, so that the name loads that scenario again (in
    every process of a swarm: ``--scenario swarm32-64uav``). None for anything else, among
    them a file or a shipped scenario of that very name."""
    text = str(name)
    stem, sep, count = text.rpartition("-")
    if not sep or not count.endswith("uav") or not count[:-3].isdigit() or Path(text).exists():
        return None
    shipped = scenario_names()
    if text in shipped or stem not in shipped:
        return None
    return stem, int(count[:-3])


def load_scenario(name_or_path: str | Path, *, n_uav: int | None = None) -> Scenario:
    """Load and validate a scenario by shipped name or path. Raises ScenarioError.

    ``n_uav``: fly it with a team of that size instead of its own (:func:`team_row_starts`); the
    scenario is named ``<name>-<n>uav`` and validated again as a whole, so every rule that depends
    on the team (attrition counts, separation of the starts) is checked for the new size. That
    name loads it again (:func:`team_layout_name`): ``load_scenario("large-32uav")`` is
    ``load_scenario("large", n_uav=32)``.
    """
    team = team_layout_name(name_or_path) if n_uav is None else None
    if team is not None:
        name_or_path, n_uav = team
    text, source = scenario_text(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from exc
    if n_uav is not None and isinstance(data.get("uav"), dict):
        data["uav"]["starts"] = team_row_starts(data, n_uav, source)
        data["name"] = f"{data.get('name', 'scenario')}-{n_uav}uav"
    return parse_scenario(data, source)
