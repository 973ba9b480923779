"""The per-UAV agent process: MAVLink link + zenoh swarm bus + obstacle tracker + policy.

Lifecycle (:meth:`AgentRunner.run`):

1. connect to the autopilot and wait until it is healthy;
2. get airborne at the UAV's start altitude through the guarded take-off
   (:mod:`sitl_bridge.agent.takeoff_guard`: the tracker and the team run from the pad on, the
   vehicle holds on the pad while the climb would meet a tracked obstacle or a peer, and the
   agent takes the climb over in OFFBOARD when the safety layer has to change it) — a vehicle
   already in the air (an agent restarted mid-mission) is never re-armed or taken off again —
   and enter OFFBOARD after streaming a zero-velocity setpoint (``--dry-run`` skips all of
   this: nothing is armed or sent);
3. every decision step (the scenario's ``step_s`` of swarm time): read telemetry, feed the
   radar into the tracker (targets seen become found targets of the team), merge peers' team
   messages (through the scenario's limited radio unless ``--comm-model off``:
   :mod:`sitl_bridge.agent.radio`; a message that carries a peer's full team map repairs the
   visits this agent missed, :class:`~sitl_bridge.agent.team.TeamKnowledge`) and liveliness,
   decide (:class:`~sitl_bridge.agent.decision.DecisionMaker`, which
   carries the policy's state and refuses a failed or late decision with a hold, logged as a
   ``policy`` event and counted in the summary's ``policy_refusals``), replace the streamed
   velocity setpoint, publish the team message (one per step, with everything of the step:
   state, found targets, new visits, and now and then the full team map), log the decision;
4. when the team has found all targets: hold (or land / return to launch) and say so on the
   bus; on Ctrl-C or SIGTERM: stop the policy, hold, leave the bus cleanly.

Its vehicle failing (HEARTBEAT ``system_status`` MAV_STATE_EMERGENCY, e.g. a planned failure of
the simulated autopilot, :mod:`sitl_bridge.autopilot.vehicle_failure`) ends the run at once,
whenever it is seen (also during take-off): the agent logs it, stops commanding (no hold, no
landing: the vehicle refuses them), publishes one team message with status ``failsafe`` (the
schema's word for it; peers also see its liveliness token go when the bus closes) and ends with
outcome ``vehicle failed`` (:mod:`sitl_bridge.agent.exit_codes`: the command exits 3).

Peers lost (:class:`~sitl_bridge.agent.team_losses.TeamLosses`: status ``failsafe`` or their
liveliness gone): a policy that plans over its team
(:class:`~sitl_bridge.agent.sweep_policy.TeamAwarePolicy`, the deployed lawnmower) is told the
members left, where they are (a lost one: its last team message) and the decision step, and
takes its share of the lost UAV's unswept lanes (or plans its lanes again over the members).

A lost autopilot link stops commanding until the link is back and has stayed up for
``relink_settle_wall_s`` (so the telemetry read is the vehicle's present state, not the last
before the loss). Then a vehicle still in the air is put back into OFFBOARD; one found
disarmed on the ground (an autopilot that restarted: a fresh vehicle, not the one that was
flying) is armed and taken off again exactly as at start (never in ``--dry-run``), counted in
the summary's ``relaunches``, then put into OFFBOARD.
Both link backends keep re-sending the last setpoint, so a watchdog thread replaces it with a
zero velocity (hover) when the decision loop has not produced one for ``stall_wall_s``.
"""

from __future__ import annotations

import logging
import math
import resource
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.geo import ned_m_to_world, world_to_ned_m
from sim.scenario import Scenario
from sitl_bridge.agent.bus_timing import BusTiming
from sitl_bridge.agent.config import ON_COMPLETE, AgentOptions
from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker, Policy, safety_config_for
from sitl_bridge.agent.eventlog import EventLog
from sitl_bridge.agent.exit_codes import VEHICLE_FAILED_OUTCOME
from sitl_bridge.agent.obstacles import TrackedObstacles
from sitl_bridge.agent.radio import TeamIntake
from sitl_bridge.agent.safety import ObstacleEstimate, PeerEstimate, SafetyConfig
from sitl_bridge.agent.swarm_clock import SwarmClock, decision_phase_s
from sitl_bridge.agent.sweep_policy import TeamAwarePolicy
from sitl_bridge.agent.takeoff_guard import DONE, GUIDE, HAND_OVER, HOLD, TAKE_OFF, TakeoffGuard, TakeoffStep
from sitl_bridge.agent.team import TeamKnowledge
from sitl_bridge.agent.team_losses import FAILED_STATUS, TeamLosses
from sitl_bridge.agent.thread_pools import blas_thread_counts
from sitl_bridge.agent.tick_profile import TickProfiler
from sitl_bridge.bus.messages import TeamMessage
from sitl_bridge.bus.session import SwarmBus
from sitl_bridge.links.base import AutopilotLink, CommandRejectedError, LinkError, VehicleTelemetry, takeoff_done
from sitl_bridge.links.sequences import ARM_TIMEOUT_S, already_airborne
from sitl_bridge.procfs import own_peak_rss_mb
from sitl_bridge.tracking.protocol import Tracker

log = logging.getLogger(__name__)

__all__ = ["ON_COMPLETE", "AgentOptions", "AgentRunner", "AgentSummary"]

#: Swarm seconds a climb may take at least before the take-off counts as failed (more for a climb
#: longer than a third of it at the guard's climb rate).
TAKEOFF_TIMEOUT_S = 60.0
#: Decision steps on the pad before the guarded take-off judges the climb: the tracker confirms a
#: track after 3 hits in its 4-scan window (:class:`sitl_bridge.tracking.config.TrackerConfig`),
#: and the server's radar scans once a step.
TRACKER_SETTLE_STEPS = 4


def reflex_context(fired: list[str], obstacles: list[ObstacleEstimate]) -> dict[str, Any]:
    """What a decision record adds when the obstacle reflex fired: the tracked obstacles the rule
    saw (``obstacle_tracks``: local NED m and m/s, radius m), so that a near miss or a collision
    can be replayed against the world's truth; nothing otherwise."""
    if "obstacle_reflex" not in fired:
        return {}
    return {"obstacle_tracks": [{"pos_ned_m": o.pos_ned_m, "vel_ned_m_s": o.vel_ned_m_s, "radius_m": o.radius_m}
                                for o in obstacles]}


@dataclass
class AgentSummary:
    """What the run did; written as the log's last record and returned."""

    uav: int
    outcome: str = "not started"
    steps: int = 0
    targets_found: int = 0
    mission_complete: bool = False
    took_off: bool = False
    link_losses: int = 0
    safety_counts: dict[str, int] = field(default_factory=dict)
    latency_ms: list[float] = field(default_factory=list)
    #: the decision thread's own CPU time of each decision (ms; latency less this is waiting)
    cpu_ms: list[float] = field(default_factory=list)
    watchdog_stops: int = 0
    relaunches: int = 0
    #: swarm seconds the last take-off waited on the pad (the tracker's settling included);
    #: whether the agent took the climb over (:mod:`sitl_bridge.agent.takeoff_guard`)
    takeoff_hold_s: float = 0.0
    takeoff_guided: bool = False
    #: decisions the policy failed (raised, NaN, bad action, too slow): each one a hold
    policy_refusals: int = 0
    #: process CPU seconds and wall seconds from the first decision to the end (search only)
    search_cpu_s: float = 0.0
    search_wall_s: float = 0.0
    bus_timing: dict[str, Any] = field(default_factory=dict)
    #: the comm model in force and what it did to peers' team messages (:meth:`TeamIntake.as_dict`)
    comm: dict[str, Any] = field(default_factory=dict)
    #: the team map at the end and its full-map exchange (:meth:`AgentRunner.team_map_summary`)
    team_map: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``search_cpu_fraction`` is the process's CPU time over wall time while it
        searched (1.0 = one core); ``blas_threads`` the loaded BLAS/OpenMP pools' sizes;
        ``decision_cpu_ms_p50``/``_p99`` the decision thread's own CPU time per decision."""
        lat = np.asarray(self.latency_ms) if self.latency_ms else np.zeros(1)
        cpu = np.asarray(self.cpu_ms) if self.cpu_ms else np.zeros(1)
        return {"uav": self.uav, "outcome": self.outcome, "steps": self.steps,
                "targets_found": self.targets_found, "mission_complete": self.mission_complete,
                "took_off": self.took_off, "link_losses": self.link_losses,
                "safety_counts": self.safety_counts, "watchdog_stops": self.watchdog_stops,
                "relaunches": self.relaunches, "policy_refusals": self.policy_refusals,
                "takeoff_hold_s": self.takeoff_hold_s, "takeoff_guided": self.takeoff_guided,
                "latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p99": float(np.percentile(lat, 99)),
                "decision_cpu_ms_p50": float(np.percentile(cpu, 50)),
                "decision_cpu_ms_p99": float(np.percentile(cpu, 99)),
                "rss_peak_mb": own_peak_rss_mb(),
                "torch_imported": "torch" in sys.modules,
                "search_cpu_fraction": self.search_cpu_s / self.search_wall_s if self.search_wall_s > 0 else None,
                "search_wall_s": self.search_wall_s, "blas_threads": blas_thread_counts(),
                "bus_timing": self.bus_timing, "comm": self.comm, "team_map": self.team_map}


def _process_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class AgentRunner:
    """One UAV's decision loop over ready-built parts (link, bus, tracker, policy); see the
    module doc. ``tracker`` is any :class:`~sitl_bridge.tracking.protocol.Tracker` (the
    agent command makes it with :func:`sitl_bridge.tracking.make_tracker`); ``safety``
    replaces the scenario's limits (:func:`~sitl_bridge.agent.decision.safety_config_for`),
    e.g. with a geofence around home."""

    def __init__(self, scenario: Scenario, policy: Policy, link: AutopilotLink, bus: SwarmBus, tracker: Tracker,
                 options: AgentOptions, clock: SwarmClock, events: EventLog,
                 safety: SafetyConfig | None = None) -> None:
        if options.on_complete not in ON_COMPLETE:
            raise ValueError(f"on_complete must be one of {ON_COMPLETE}, got {options.on_complete!r}")
        if not 0 <= options.uav < scenario.n_uav:
            raise ValueError(f"--uav {options.uav} is not a UAV of scenario '{scenario.name}' "
                             f"(0..{scenario.n_uav - 1})")
        self.scenario = scenario
        self.link = link
        self.bus = bus
        self.options = options
        self.clock = clock
        self.events = events
        self._profile = TickProfiler(options.uav)
        self.maker = DecisionMaker(scenario, policy, options.uav,
                                   safety or safety_config_for(scenario, options.max_speed_m_s,
                                                               brake_accel_m_s2=options.brake_accel_m_s2),
                                   greedy=options.greedy,
                                   seed=options.sample_seed,
                                   decision_budget_s=clock.wall_seconds(scenario.space.step_s))
        self._mpu = scenario.space.meters_per_unit
        self.obstacles = TrackedObstacles(tracker, radar_range_m=scenario.uav.radar_range * self._mpu,
                                          default_radius_m=0.5 * self._mpu)
        self.team = TeamKnowledge(scenario, options.uav, map_digest_steps=options.map_digest_steps)
        self.intake = TeamIntake.for_scenario(scenario, options.comm_model, options.uav, options.comm_seed)
        self.losses = TeamLosses(scenario.n_uav, options.uav)
        self._team_policy = policy if isinstance(policy, TeamAwarePolicy) else None
        self.bus_timing = BusTiming()
        self._search_start: tuple[float, float] | None = None  # (wall monotonic s, process CPU s)
        self.summary = AgentSummary(uav=options.uav)
        self.stop_event = threading.Event()
        self._seq = 0
        self._commanding = False
        self._last_command_wall_s = time.monotonic()
        self._link_back_wall_s: float | None = None
        self._link_lock = threading.Lock()

    # ----------------------------------------------------------------- lifecycle
    def run(self) -> AgentSummary:
        """Fly the mission; returns the summary (also logged). Never raises on Ctrl-C."""
        watchdog = threading.Thread(target=self._watchdog, name=f"agent{self.options.uav}-watchdog", daemon=True)
        try:
            if self._start():
                watchdog.start()
                self._loop()
        except KeyboardInterrupt:
            self.summary.outcome = "interrupted"
        finally:
            self.stop_event.set()
            self._finish()
        return self.summary

    def _watchdog(self) -> None:
        """Hover when the decision loop stalls (the links re-send the last setpoint forever)."""
        while not self.stop_event.wait(0.1):
            stalled = time.monotonic() - self._last_command_wall_s > self.options.stall_wall_s
            if stalled and self._commanding and self.link.link_alive():
                try:
                    self.link.set_velocity_ned(0.0, 0.0, 0.0)
                except LinkError as exc:
                    log.warning("watchdog could not stop the vehicle: %s", exc)
                self.summary.watchdog_stops += 1
                self._last_command_wall_s = time.monotonic()
                self._log_link("decision loop stalled: hovering")

    def start_altitude_m(self) -> float:
        """Take-off altitude above home: the scenario start height of this UAV, metres."""
        return float(self.scenario.uav.starts[self.options.uav][2] * self._mpu)

    def _start(self) -> bool:
        """Connect, get airborne, enter OFFBOARD; False when the vehicle failed meanwhile."""
        self.summary.outcome = "connecting"
        self.link.connect(self.options.connect_timeout_s)
        if self._vehicle_failed_now():  # already lost: the first HEARTBEAT says so
            return False
        try:
            self._get_ready()
        except LinkError:
            if not self._vehicle_failed_now():
                raise
            return False
        if self._vehicle_failed_now():
            return False
        if self.stop_event.is_set():  # stopped during the take-off
            self.summary.outcome = "interrupted"
            return False
        self._log_policy_start()
        self._log_comm_start()
        self.summary.outcome = "searching"
        self.start_s = self.clock.now()
        self._search_start = (time.monotonic(), _process_cpu_s())
        return True

    def _get_ready(self) -> None:
        self.link.wait_healthy(self.options.connect_timeout_s)
        self._log_link("connected")
        self.link.on_link_change(self._on_link_change)
        self._publish("starting")
        if self.options.dry_run:
            log.warning("dry run: not arming, not taking off, not sending setpoints")
        else:
            self.summary.took_off = self._take_off()
            if self.stop_event.is_set():
                return
            self._enter_offboard()
            self._commanding = True

    def _peer_estimates(self, now: float) -> list[PeerEstimate]:
        """The heard peers at swarm time ``now`` for the safety layer."""
        return [PeerEstimate(p.pos_ned_m, p.vel_ned_m_s) for p in self.team.peers(now)]

    def _take_off(self) -> bool:
        """Get up to the start altitude through the guarded take-off (module docstring, 2.), one
        :class:`TakeoffGuard` step per decision period, the bus drained and the own state
        published ("starting") each step. False, and nothing done, for a vehicle already in the
        air; True once up (or when stopped after the take-off began). Raises LinkError when the
        climb does not reach the altitude in time, the link is lost or the vehicle fails meanwhile
        (at start the agent then ends with that error, as the autopilot's own take-off timing out
        did; on a relink the next step tries again)."""
        if already_airborne(self.link):
            return False
        altitude_m = self.start_altitude_m()
        guard = TakeoffGuard(self.maker.safety, altitude_m, settle_s=TRACKER_SETTLE_STEPS * self.scenario.space.step_s)
        climb_limit_s = max(TAKEOFF_TIMEOUT_S, 3.0 * altitude_m / guard.climb_m_s)
        period_wall_s = self.clock.wall_seconds(self.scenario.space.step_s)
        started_s: float | None = None
        last: tuple[str, str] | None = None
        while not self.stop_event.is_set():
            now = self.clock.now()
            telemetry = self.link.telemetry()
            if not telemetry.link_alive:
                raise LinkError("the autopilot link was lost during the take-off")
            if telemetry.in_emergency:
                raise LinkError("the vehicle failed during its take-off")
            self._ingest_bus(now, telemetry)
            step = guard.step(now, np.asarray(telemetry.position_ned_m, float),
                              np.asarray(telemetry.velocity_ned_m_s, float), takeoff_done(telemetry, altitude_m),
                              self.obstacles.estimates(now), self._peer_estimates(now))
            if (step.action, step.reason) != last or step.action == HAND_OVER:
                self._log_takeoff(now, step, guard, telemetry)
            last = (step.action, step.reason)
            if step.action == TAKE_OFF:
                self.link.arm(ARM_TIMEOUT_S)
                self.link.takeoff(altitude_m, wait=False)
                started_s = now
            elif step.action in (HAND_OVER, GUIDE):
                if step.action == HAND_OVER:
                    self._enter_offboard(tuple(step.vel_ned_m_s.tolist()))
                    self._commanding = True
                else:
                    self.link.set_velocity_ned(*step.vel_ned_m_s.tolist())
                self._last_command_wall_s = time.monotonic()
            elif step.action == DONE:
                break
            if started_s is not None and now - started_s > climb_limit_s:
                raise LinkError(f"take-off to {altitude_m:g} m not reached in {climb_limit_s:.0f} s of climb")
            self._publish("starting")
            self.stop_event.wait(period_wall_s)
        self.summary.takeoff_hold_s = guard.held_s
        self.summary.takeoff_guided = guard.guided
        return started_s is not None

    def _log_takeoff(self, now: float, step: TakeoffStep, guard: TakeoffGuard, telemetry: VehicleTelemetry) -> None:
        """A take-off record: what the guard answered (a change of answer, and every hand-over)."""
        clearance = step.clearance_m if math.isfinite(step.clearance_m) else None
        if step.action == HOLD and step.reason == "settling":
            log.info("uav %d: on the pad for %.1f s while the tracker settles", self.options.uav, guard.settle_s)
        elif step.action == TAKE_OFF:
            log.info("uav %d: taking off after %.1f s on the pad (%s)", self.options.uav, guard.held_s, step.reason)
        elif step.action == HOLD:
            log.warning("uav %d: holding on the pad: the climb would meet a track or a peer (%s, clearance %s m)",
                        self.options.uav, ", ".join(step.fired) or "obstacle ahead of the climb",
                        "-" if clearance is None else f"{clearance:.1f}")
        elif step.action == HAND_OVER:
            log.warning("uav %d: taking the climb over at %.1f m up (%s)", self.options.uav,
                        -float(telemetry.position_ned_m[2]), ", ".join(step.fired))
        self.events.write("takeoff", now, action=step.action, reason=step.reason, phase=guard.phase,
                          fired=list(step.fired),
                          clearance_m=clearance, pos_ned_m=telemetry.position_ned_m,
                          vel_ned_m_s=step.vel_ned_m_s, held_s=guard.held_s)

    def _vehicle_failed_now(self) -> bool:
        """If the vehicle says it is lost (MAV_STATE_EMERGENCY on a live link), end the run as
        the module docstring says and return True."""
        telemetry = self.link.telemetry()
        if not (telemetry.link_alive and telemetry.in_emergency):
            return False
        with self._link_lock:
            self._commanding = False
            self.summary.outcome = VEHICLE_FAILED_OUTCOME
        log.error("uav %d: VEHICLE FAILED: the autopilot reports MAV_STATE_EMERGENCY; no more commands, "
                  "telling the team and leaving the swarm", self.options.uav)
        self._log_link("vehicle failed: MAV_STATE_EMERGENCY, not commanding, leaving")
        self._publish(FAILED_STATUS)
        return True

    def _enter_offboard(self, initial_vel_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
                        attempts: int = 4, retry_wall_s: float = 0.5) -> None:
        """Stream ``initial_vel_ned_m_s`` (m/s NED; a hover by default) and switch to OFFBOARD,
        retried on a refusal: a vehicle refuses
        OFFBOARD until setpoints reach it, and on a lossy or reordering link the mode command
        can overtake the first ones (the link keeps streaming them in between)."""
        for attempt in range(1, attempts + 1):
            try:
                self.link.start_offboard(initial_vel_ned_m_s)
                return
            except CommandRejectedError as exc:
                if attempt == attempts:
                    raise
                log.warning("OFFBOARD refused (%s); retrying in %.1f s (%d/%d)", exc, retry_wall_s, attempt, attempts)
                self.stop_event.wait(retry_wall_s)

    def _loop(self) -> None:
        """Decide every ``step_s`` of swarm time at this UAV's phase of the step
        (:func:`~sitl_bridge.agent.swarm_clock.decision_phase_s`: the swarm's agents take turns
        instead of waking together). A step that overran is followed at once by the next
        decision, which stays on the phase grid (no burst of catch-up decisions)."""
        step_s = self.scenario.space.step_s
        period_wall_s = self.clock.wall_seconds(step_s)
        if self.stop_event.wait(self.clock.wall_until_phase(
                decision_phase_s(self.options.uav, step_s, self.scenario.n_uav), step_s)):
            return
        next_wall = self.clock.monotonic_s()
        limit_s = self.options.max_mission_s or self.scenario.episode.max_steps * step_s
        while not self.stop_event.is_set():
            try:
                with self._profile:
                    if self._tick():
                        return
            except LinkError as exc:
                log.warning("autopilot link error: %s", exc)
                self._log_link(f"link error: {exc}")
            if self.clock.now() - self.start_s > limit_s:
                self.summary.outcome = "time limit"
                log.warning("mission time limit of %.0f s reached", limit_s)
                return
            next_wall += period_wall_s
            late_s = self.clock.monotonic_s() - next_wall
            if late_s > 0:  # overran: decide at once, from the last slot of the grid passed
                next_wall += math.floor(late_s / period_wall_s) * period_wall_s
            elif self.stop_event.wait(-late_s):
                return

    def _finish(self) -> None:
        self._profile.dump()
        try:
            if self._commanding and self.link.link_alive():
                self._complete_action()
        except LinkError as exc:
            log.warning("could not hand the vehicle back: %s", exc)
        if self.summary.outcome != VEHICLE_FAILED_OUTCOME:  # a failed one said "failsafe", its last word
            self._publish("done" if self.summary.mission_complete else "holding")
        self.summary.targets_found = len(self.team.found_targets)
        if self._search_start is not None:
            self.summary.search_wall_s = time.monotonic() - self._search_start[0]
            self.summary.search_cpu_s = _process_cpu_s() - self._search_start[1]
        self.summary.bus_timing = self.bus_timing.as_dict()
        self.summary.comm = self.intake.as_dict()
        self.summary.team_map = self.team_map_summary()
        self.events.write("summary", self.clock.now(), **self.summary.as_dict(), bus=self.bus.stats())

    def team_map_summary(self) -> dict[str, Any]:
        """JSON-ready: explored cells of the team map and the map itself (``map``: the wire
        form of :class:`~sitl_bridge.bus.visit_map.VisitMap`), full maps sent by reason, maps
        merged from peers and the cells they made explored here."""
        return {"explored_cells": self.team.explored_cells, "maps_sent": dict(self.team.maps_sent),
                "maps_merged": self.team.maps_merged, "map_cells_learned": self.team.map_cells_learned,
                "map_digest_steps": self.team.map_digest_steps, "map": self.team.explored_map().to_wire()}

    def _complete_action(self) -> None:
        action = self.options.on_complete
        if action == "land":
            self.link.land()
        elif action == "rtl":
            self.link.return_to_launch()
        else:
            self.link.hold()
        self._commanding = False
        self._log_link(f"mission end: {action}")

    # ----------------------------------------------------------------- one step
    def _tick(self) -> bool:
        """One decision step; True when the run ends here (the mission complete or the vehicle failed)."""
        t0, cpu0 = time.perf_counter(), time.thread_time()
        now = self.clock.now()
        if self._vehicle_failed_now():
            return True
        telemetry = self.link.telemetry()
        if not self._link_ok(telemetry):
            return False
        self._ingest_bus(now, telemetry)
        pos = np.asarray(telemetry.position_ned_m, float)
        self.team.record_own_position(pos)
        inputs = DecisionInputs(
            pos_ned_m=pos, vel_ned_m_s=np.asarray(telemetry.velocity_ned_m_s, float),
            obstacles=self.obstacles.estimates(now), peers=self._peer_estimates(now),
            visits=self.team.visits, found_targets=len(self.team.found_targets), step=self.summary.steps,
            heard=self.team.take_heard(now))
        complete = self.team.all_found(self.scenario.n_targets)
        decision = self.maker.decide(inputs)
        if decision.refusal is not None:
            self._log_refusal(now, decision.refusal)
        if not complete and self._commanding:
            self.link.set_velocity_ned(*decision.safe_vel_ned_m_s.tolist())
            self._last_command_wall_s = time.monotonic()
        latency_ms, cpu_ms = (time.perf_counter() - t0) * 1e3, (time.thread_time() - cpu0) * 1e3
        self.summary.latency_ms.append(latency_ms)
        self.summary.cpu_ms.append(cpu_ms)
        for rule in decision.safety_fired:
            self.summary.safety_counts[rule] = self.summary.safety_counts.get(rule, 0) + 1
        self.events.write("decision", now, step=self.summary.steps, pos_ned_m=pos, action=decision.action,
                          vel_ned_m_s=decision.safe_vel_ned_m_s, policy_vel_ned_m_s=decision.policy_vel_ned_m_s,
                          safety=decision.safety_fired, tracks=len(inputs.obstacles), peers=len(inputs.peers),
                          found=len(self.team.found_targets), explored=self.team.explored_cells, latency_ms=latency_ms,
                          cpu_ms=cpu_ms,
                          sent=bool(self._commanding and not complete), vehicle_vel_ned_m_s=inputs.vel_ned_m_s,
                          **reflex_context(decision.safety_fired, inputs.obstacles))
        self.summary.steps += 1
        if complete:
            self.summary.mission_complete = True
            self.summary.outcome = "complete"
            self._publish("done")
            log.info("team found all %d targets", self.scenario.n_targets)
            if self._commanding:
                self._complete_action()
            self.stop_event.wait(self.clock.wall_seconds(0) + self.options.linger_s)
            return True
        self._publish("searching")
        return False

    def _log_policy_start(self) -> None:
        """Say how the policy starts: a fresh process (also an agent restarted mid-mission)
        starts from the policy's initial state, zeros; a relink keeps the state it had."""
        contract = self.maker.policy.contract
        mode = "greedy" if self.maker.greedy else "sampled"
        log.info("uav %d: policy (%s, %s) starts from its initial state (state_dim %d, zeros)",
                 self.options.uav, contract.source, mode, contract.state_dim)
        self.events.write("policy", self.clock.now(), event="start", source=contract.source, mode=mode,
                          state_dim=contract.state_dim, state="zeros", advisor=contract.advisor)

    def _log_comm_start(self) -> None:
        """Say which comm model the peers' team messages go through (``--comm-model``)."""
        log.info("uav %d: comm model %s", self.options.uav, self.intake.describe())
        self.events.write("comm", self.clock.now(), event="start", **self.intake.as_dict())

    def _log_refusal(self, now: float, why: str) -> None:
        """The decision guard refused the policy's decision: the vehicle holds; count and say why."""
        self.summary.policy_refusals += 1
        log.warning("uav %d: policy decision refused, holding: %s", self.options.uav, why)
        self.events.write("policy", now, event="refused", step=self.summary.steps, reason=why)

    def _link_ok(self, telemetry: VehicleTelemetry) -> bool:
        if telemetry.link_alive:
            return self._relink() if self.summary.outcome == "link lost" else True
        self._link_back_wall_s = None
        self._mark_link_lost()
        return False

    def _mark_link_lost(self) -> None:
        """Stop commanding at once; called by the link monitor's callback the moment the
        heartbeat times out (and again, harmlessly, by the next decision step)."""
        with self._link_lock:
            if self.summary.outcome != "searching":
                return
            self.summary.link_losses += 1
            self.summary.outcome = "link lost"
            self._commanding = False
        self._log_link("link lost: not commanding")

    def _on_link_change(self, alive: bool) -> None:
        if not alive:
            self._mark_link_lost()

    def _relink(self) -> bool:
        """The link is back after a loss: resume once it has stayed up ``relink_settle_wall_s``
        (see the module docstring). Always False: while settling nothing is commanded, and the
        step that resumes (which may have taken off) decides nothing on its telemetry read
        before; the next step does. A LinkError (e.g. arming refused) leaves the agent in
        "link lost", so the next step tries again."""
        now = time.monotonic()
        if self._link_back_wall_s is None:
            self._link_back_wall_s = now
            self._log_link("link back: waiting for fresh telemetry")
        if now - self._link_back_wall_s < self.options.relink_settle_wall_s:
            return False
        if not self.options.dry_run:
            self.link.wait_healthy(self.options.connect_timeout_s)
            if self._take_off():
                self.summary.relaunches += 1
                self._log_link("link back: vehicle was disarmed on the ground (autopilot restarted): took off again")
            self._log_link("link back: re-entering offboard")
            self._enter_offboard()
            self._commanding = True
        self.summary.outcome = "searching"
        self._link_back_wall_s = None
        return False

    def _ingest_bus(self, now: float, telemetry: VehicleTelemetry) -> None:
        lost_before = self.losses.lost
        for event in self.bus.poll_peer_events():
            self.losses.note_liveliness(event.uav, event.alive)
            self.team.peer_alive(event.uav, event.alive)
            if not event.alive:
                self.bus_timing.forget(event.uav)
            self.events.write("bus", now, peer=event.uav, alive=event.alive)
        own_pos = np.nan_to_num(telemetry.position_ned_m if telemetry.has_position else world_to_ned_m(
            np.asarray(self.scenario.uav.starts[self.options.uav]), self._mpu))
        for msg, heard in self.bus.poll_team():
            if msg.status == "searching":  # take-off and the end are silent by design: not gaps
                self.bus_timing.record(msg.uav, msg.stamp_s, heard)  # the bus's timing, before the radio model
            else:
                self.bus_timing.forget(msg.uav)
            self.intake.offer(msg, heard, own_pos, self.summary.steps)
        for msg, heard in self.intake.deliver(self.summary.steps, now):  # what the radio carried
            self.losses.note_status(msg.uav, msg.status)  # a peer's failure is heard through the radio too
            self._merge_team(now, msg, heard)
        for radar, heard in self.bus.poll_radar():
            self.clock.observe(radar.stamp_s, heard)
            report = self.obstacles.ingest(radar, sensor_pos_m=telemetry.position_ned_m)
            for det in radar.detections:
                if det.kind == "target":
                    self.team.add_found_target(det.pos_ned_m, radar.stamp_s, found_by=self.options.uav,
                                               target_id=det.sensor_id)
            if report is not None and (report.initiated or report.deleted or report.confirmed_ids):
                self.events.write("track", now, initiated=report.initiated, deleted=report.deleted,
                                  confirmed_ids=report.confirmed_ids,
                                  confirmed=self.obstacles.confirmed())
        if self.losses.lost != lost_before:
            self._team_lost_peers(now, telemetry, sorted(self.losses.lost - lost_before))

    def _merge_team(self, now: float, msg: TeamMessage, heard: float) -> None:
        """Merge one delivered team message; log a refusal (other than a repeat) and a full map."""
        result = self.team.merge(msg, heard)
        if not result.accepted and result.reason not in ("duplicate", "out_of_order"):
            log.warning("uav %d: team message %d of uav %d refused: %s", self.options.uav, msg.seq, msg.uav,
                        result.reason)
            self.events.write("team", now, refused=result.reason, peer=msg.uav, seq=msg.seq)
        elif result.had_map:
            self.events.write("map", now, peer=msg.uav, seq=msg.seq, new_cells=result.map_cells,
                              explored=self.team.explored_cells)

    def _team_lost_peers(self, now: float, telemetry: VehicleTelemetry, newly_lost: list[int]) -> None:
        """Peers were lost: log it, and let a team-aware policy plan over the members left
        (positions: own telemetry, peers' last team messages, the scenario start if never heard)."""
        members = self.losses.members()
        log.warning("uav %d: lost peer(s) %s; the team searches on with UAVs %s", self.options.uav, newly_lost,
                    np.flatnonzero(members).tolist())
        self.events.write("team", now, lost=newly_lost, members=np.flatnonzero(members).tolist())
        if self._team_policy is None:
            return
        positions = np.asarray(self.scenario.uav.starts, float).copy()
        for peer in self.team.peers(now, include_stale=True):
            positions[peer.uav] = ned_m_to_world(peer.pos_ned_m, self._mpu)
        if telemetry.has_position:
            positions[self.options.uav] = ned_m_to_world(np.asarray(telemetry.position_ned_m, float), self._mpu)
        self._team_policy.plan_over(members, positions, self.summary.steps)

    def _publish(self, status: str) -> None:
        telemetry = self.link.telemetry()
        pos = telemetry.position_ned_m if telemetry.has_position else world_to_ned_m(
            np.asarray(self.scenario.uav.starts[self.options.uav]), self._mpu)
        vel = telemetry.velocity_ned_m_s if telemetry.has_position else np.zeros(3)
        msg = self.team.team_message(self._seq, self.clock.now(), np.nan_to_num(pos), np.nan_to_num(vel), status,
                                     mission_complete=self.summary.mission_complete)
        self._seq += 1
        if msg.explored_map is not None:
            self.events.write("map", msg.stamp_s, sent=self.team.last_map_reason, seq=msg.seq,
                              explored=msg.explored_map.n_explored)
        try:
            self.bus.publish_team(msg)
        except Exception as exc:  # the bus must never take the agent down
            log.warning("team publish failed: %s", exc)

    def _log_link(self, what: str) -> None:
        log.info("uav %d: %s", self.options.uav, what)
        self.events.write("link", self.clock.now(), event=what)
