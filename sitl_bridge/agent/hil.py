"""Hardware-in-the-loop guards of ``swarmsearch agent``: arming consent, a geofence around
home, and agreement between scenario, policy and vehicle before anything flies.

- :func:`vehicle_is_real`: a connection URL counts as a local simulator when it is UDP on a
  loopback address, or ``udpin`` on the wildcard ``0.0.0.0`` (PX4 SITL's own convention:
  instance i sends to 14540+i on this machine). Serial, TCP and UDP to or on any other
  address are a real vehicle. ``--real-vehicle`` (which ``launch_scripts/hil_agent.sh`` always
  passes) says "real" whatever the URL, for a radio link forwarded to ``0.0.0.0``.
- :func:`check_arm_consent`: a real vehicle is armed only with ``--arm``; without it the agent
  refuses to start unless ``--dry-run`` (which never arms or sends setpoints).
- :func:`fenced_safety_config`: ``--geofence-m R`` intersects the scenario box with a box of
  half-width R metres (north and east) around the UAV's home and R metres up from it; the
  safety layer then zeroes any velocity component that would leave it.
- :class:`HomeCheckedLink`: once the vehicle is healthy, its first GPS fix must lie within
  ``max_offset_m`` of where the scenario puts UAV i's start (the scenario's home lat/lon/alt
  is the world origin; the start is ``uav.starts[i]`` on the ground). A vehicle already in
  the air (an agent restarted mid-flight) must be inside the scenario box instead. A mismatch
  raises :class:`VehicleMismatchError` before anything is armed.
- The vehicle's own local frame (:class:`ScenarioFrame`): a real PX4 or ArduPilot vehicle's
  local NED origin is where its estimator started (each vehicle of a multi-vehicle SITL has
  its own), not the scenario's corner. At the check the agent places the vehicle in the
  scenario from its global position (GLOBAL_POSITION_INT: lat, lon, alt AMSL) and the
  scenario's home, and keeps the offset between the two frames; :meth:`HomeCheckedLink.telemetry`
  reports positions in the scenario's frame from then on. Velocities need no change: NED
  axes are parallel whatever the origin (over a search area a few km wide), so velocity
  commands go to the vehicle as they are.

The policy/scenario match (action set, observation size) is checked by the artifact loader.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.geo import GeoOrigin, world_to_ned_m
from sim.scenario import Scenario
from sitl_bridge.agent.config import DEFAULT_MAX_HOME_OFFSET_M
from sitl_bridge.agent.safety import SafetyConfig
from sitl_bridge.links.base import AutopilotLink, LinkError, VehicleTelemetry
from sitl_bridge.mavlink.urls import LinkUrl

__all__ = ["DEFAULT_MAX_HOME_OFFSET_M", "HomeCheckedLink", "ScenarioFrame", "VehicleMismatchError",
           "check_arm_consent", "check_vehicle_position", "fenced_safety_config", "home_ned_m", "vehicle_is_real"]


class VehicleMismatchError(LinkError, ValueError):
    """The vehicle is not where the scenario says UAV i starts (or its frame differs)."""


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def vehicle_is_real(url: LinkUrl, force_real: bool = False) -> bool:
    """True unless the parsed connection ``url`` is a local simulator's (see the module docstring)."""
    if force_real:
        return True
    if not url.is_udp:
        return True
    if _loopback(url.host):
        return False
    return not (url.scheme == "udpin" and url.host == "0.0.0.0")


def check_arm_consent(url: LinkUrl, *, arm: bool, dry_run: bool, force_real: bool = False) -> None:
    """Raise ValueError when a real vehicle would be armed without ``--arm``."""
    if dry_run or arm or not vehicle_is_real(url, force_real):
        return
    why = "--real-vehicle was given" if force_real else f"{url} is not a local simulator's URL"
    raise ValueError(f"refusing to arm a real vehicle without --arm ({why}): add --arm to confirm that this "
                     "agent may arm, take off and fly it, or --dry-run to connect, track and decide without "
                     "ever arming or sending setpoints")


def home_ned_m(scenario: Scenario, uav: int) -> np.ndarray:
    """(3,) local NED metres of UAV ``uav``'s start on the ground (its home)."""
    x, y, _ = scenario.uav.starts[uav]
    return world_to_ned_m(np.array([x, y, 0.0]), scenario.space.meters_per_unit)


def fenced_safety_config(base: SafetyConfig, scenario: Scenario, uav: int, radius_m: float) -> SafetyConfig:
    """``base`` with its fence cut down to R metres around UAV ``uav``'s home (see module doc).

    Raises ValueError when R is not positive or the take-off altitude lies outside the fence.
    """
    if not (math.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"--geofence-m must be a positive number of metres, got {radius_m}")
    home = home_ned_m(scenario, uav)
    around_lo = home + np.array([-radius_m, -radius_m, -radius_m])
    around_hi = home + np.array([radius_m, radius_m, 0.0])
    lo = np.maximum(np.asarray(base.fence_min_ned), around_lo)
    hi = np.minimum(np.asarray(base.fence_max_ned), around_hi)
    takeoff_up_m = scenario.uav.starts[uav][2] * scenario.space.meters_per_unit
    if takeoff_up_m > radius_m - base.fence_margin_m:
        raise ValueError(f"--geofence-m {radius_m:g}: UAV {uav} takes off to {takeoff_up_m:g} m, which is not "
                         f"inside the fence (R minus the {base.fence_margin_m:g} m margin)")
    if np.any(hi - lo < 2 * base.fence_margin_m):
        raise ValueError(f"--geofence-m {radius_m:g}: the fence around UAV {uav}'s home and the scenario box "
                         "leave no room to fly")
    return dataclasses.replace(base, fence_min_ned=tuple(lo.tolist()), fence_max_ned=tuple(hi.tolist()))


@dataclass(frozen=True)
class ScenarioFrame:
    """The vehicle's local NED frame against the scenario's: ``offset_ned_m`` (3,) metres is
    added to a local position to get the scenario-frame one (the scenario's world origin is
    its [home] lat/lon/alt)."""

    offset_ned_m: np.ndarray

    @classmethod
    def from_fix(cls, scenario: Scenario, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                 local_pos_ned_m: np.ndarray) -> ScenarioFrame:
        """The frame of a vehicle whose global position (degrees, metres AMSL; a NaN altitude
        keeps the local down axis as it is) and local position (m NED) were read together."""
        sc = scenario
        origin = GeoOrigin(sc.home.lat_deg, sc.home.lon_deg, sc.home.alt_m)
        alt = alt_amsl_m if math.isfinite(alt_amsl_m) else sc.home.alt_m
        in_scenario = origin.geodetic_to_ned(np.array([lat_deg, lon_deg, alt]))
        offset = in_scenario - np.asarray(local_pos_ned_m, dtype=float)
        if not math.isfinite(alt_amsl_m):
            offset[2] = 0.0
        return cls(offset)

    def to_scenario(self, local_pos_ned_m: np.ndarray) -> np.ndarray:
        """(3,) scenario-frame metres NED of a local position (m NED)."""
        return np.asarray(local_pos_ned_m, dtype=float) + self.offset_ned_m


def check_vehicle_position(scenario: Scenario, uav: int, lat_deg: float, lon_deg: float, pos_ned_m: np.ndarray,
                           airborne: bool, max_offset_m: float) -> None:
    """Raise VehicleMismatchError unless the vehicle is where the scenario expects it; ``pos_ned_m``
    is its position in the scenario's frame (see :class:`ScenarioFrame`), used for a vehicle in the air."""
    sc = scenario
    mpu = sc.space.meters_per_unit
    if airborne:
        size = world_to_ned_m(np.asarray(sc.space.size), mpu)
        lo, hi = np.minimum(0.0, size), np.maximum(0.0, size)
        if not np.all((pos_ned_m >= lo - max_offset_m) & (pos_ned_m <= hi + max_offset_m)):
            raise VehicleMismatchError(f"the vehicle is in the air at local NED {np.round(pos_ned_m, 1).tolist()} m, "
                                       f"outside scenario '{sc.name}' (NED box {lo.tolist()}..{hi.tolist()} m)")
        return
    origin = GeoOrigin(sc.home.lat_deg, sc.home.lon_deg, sc.home.alt_m)
    home = home_ned_m(sc, uav)
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        raise VehicleMismatchError("the vehicle reports no GPS position: cannot check it against the scenario")
    fix_ned = origin.geodetic_to_ned(np.array([lat_deg, lon_deg, sc.home.alt_m]))
    gps_off = float(np.hypot(*(fix_ned[:2] - home[:2])))
    if gps_off > max_offset_m:
        raise VehicleMismatchError(
            f"the vehicle's GPS fix ({lat_deg:.6f}, {lon_deg:.6f}) is {gps_off:.0f} m from where scenario "
            f"'{sc.name}' puts UAV {uav}'s start (more than {max_offset_m:g} m): wrong vehicle, wrong --uav, or the "
            f"scenario's [home] (lat {sc.home.lat_deg}, lon {sc.home.lon_deg}) is not this field")


class HomeCheckedLink:
    """An :class:`AutopilotLink` whose ``wait_healthy`` also runs :func:`check_vehicle_position`
    and finds the vehicle's :class:`ScenarioFrame` (:attr:`frame`); :meth:`telemetry` then gives
    positions in the scenario's frame. Everything else is passed through unchanged."""

    def __init__(self, link: AutopilotLink, scenario: Scenario, uav: int,
                 max_offset_m: float = DEFAULT_MAX_HOME_OFFSET_M, gps_wait_s: float = 5.0) -> None:
        self._link, self._scenario, self._uav = link, scenario, uav
        self.max_offset_m, self.gps_wait_s = max_offset_m, gps_wait_s
        self.checked = False
        self.frame: ScenarioFrame | None = None

    def wait_healthy(self, timeout_s: float = 30.0) -> None:
        self._link.wait_healthy(timeout_s)
        deadline = time.monotonic() + self.gps_wait_s
        t = self._link.telemetry()
        while not (math.isfinite(t.lat_deg) and math.isfinite(t.lon_deg) and t.has_position) \
                and time.monotonic() < deadline:
            time.sleep(0.05)
            t = self._link.telemetry()
        frame = None
        if math.isfinite(t.lat_deg) and math.isfinite(t.lon_deg) and t.has_position:
            frame = ScenarioFrame.from_fix(self._scenario, t.lat_deg, t.lon_deg, t.alt_amsl_m,
                                           np.asarray(t.position_ned_m))
        pos = frame.to_scenario(t.position_ned_m) if frame is not None else np.asarray(t.position_ned_m)
        check_vehicle_position(self._scenario, self._uav, t.lat_deg, t.lon_deg, pos,
                               airborne=bool(t.armed and t.in_air), max_offset_m=self.max_offset_m)
        self.frame = frame
        self.checked = True

    def telemetry(self) -> VehicleTelemetry:
        """The link's telemetry with ``position_ned_m`` in the scenario's frame (once checked)."""
        t = self._link.telemetry()
        if self.frame is None or not t.has_position:
            return t
        return dataclasses.replace(t, position_ned_m=self.frame.to_scenario(t.position_ned_m))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._link, name)
