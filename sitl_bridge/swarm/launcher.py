"""Fly a whole simulated swarm from one process: server, agents, live progress, report.

:func:`run_swarm` starts ``swarmsearch sitl`` (one process, all vehicles) and one
``swarmsearch agent`` per UAV as child processes (:mod:`.processes`), all sharing one swarm
id, one clock epoch and one zenoh hub: the launcher's own watcher session listens on a free
loopback TCP port and every child connects to it with multicast scouting off, so concurrent
runs on one machine never meet; zenoh's gossip then links the children to each other
directly (peer to peer), so the hub carries no agent-to-agent traffic and may go first. With
``bus="router"`` (``--bus router``) a zenoh router child is the hub instead and every process
is its client (:mod:`.bus_topology`); it is stopped last.

End of a run: when every agent has exited (each leaves once the team has found every
target, or at its mission time limit), on ``timeout_s``, on Ctrl-C / SIGTERM, or when the
server dies. An agent that ends its mission unfinished in order (exit
:data:`~sitl_bridge.agent.exit_codes.EXIT_MISSION_UNFINISHED` after its log's summary record:
its time limit, e.g. ``swarmsearch bench swarm``'s ``--max-mission-s``) is no crash and is logged
as such. A crashed agent (another non-zero exit the launcher did not ask for, e.g. SIGKILL, exit 2
or an exit 1 with no summary) is
reported and the others fly on: the swarm is built to lose a member (its liveliness token
lapses and its peers carry on), and the report then says ``success: false`` with the UAV
listed in ``agents_failed``. A planned vehicle failure (scenario ``[attrition]``: the server
fails the vehicle, its agent exits :data:`~sitl_bridge.agent.exit_codes.EXIT_VEHICLE_FAILED`)
is no crash: the report lists it in ``uav_failures`` (the server's record) and the survivors'
search decides ``success``. Agents are stopped first (SIGINT: they hold and leave the bus),
then the server (SIGINT: it writes its statistics); anything left gets SIGTERM, then SIGKILL
to its process group.
"""

from __future__ import annotations

import contextlib
import json
import logging
import signal
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim.scenario import Scenario, load_scenario
from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.agent.exit_codes import EXIT_MISSION_UNFINISHED, EXIT_VEHICLE_FAILED
from sitl_bridge.sitl.personalities import horizontal_accel_m_s2
from sitl_bridge.swarm import report as rep
from sitl_bridge.swarm.agent_waves import start_in_waves, wave_size
from sitl_bridge.swarm.argv import ZenohArgs, agent_argv, policy_meta_args, sitl_argv
from sitl_bridge.swarm.bus_topology import SwarmBusSetup, check_topology, open_swarm_bus
from sitl_bridge.swarm.plots import plots_available, save_trajectory_plots
from sitl_bridge.swarm.ports import free_udp_block
from sitl_bridge.swarm.preflight import check_open_files, check_team_size
from sitl_bridge.swarm.proc_sampler import ProcessSampler
from sitl_bridge.swarm.processes import Child, ProcessGroupSet, python_module_argv
from sitl_bridge.swarm.progress import ProgressDisplay
from sitl_bridge.swarm.realtime import real_time_figures, setpoint_rate_hz
from sitl_bridge.swarm.tlogs import read_tlog
from sitl_bridge.swarm.watch import SwarmWatcher, WorldRecorder
from sitl_bridge.web.live import LivePage
from sitl_bridge.web.scenario_box import scenario_box_m

log = logging.getLogger(__name__)

PX4_BASE_PORT, PX4_BIND_BASE_PORT = 14540, 14580
#: Wall seconds allowed on top of the mission itself: process start-up, connect, take-off.
STARTUP_ALLOWANCE_S = 90.0


@dataclass(frozen=True)
class SwarmConfig:
    """One swarm run. Times in wall seconds unless named sim."""

    scenario: str = "paper"
    vehicles: int | None = None
    policy: str | None = None
    #: contract metadata of an .onnx model without swarmsearch metadata (--policy-meta), (key, value) pairs
    policy_meta: tuple[tuple[str, str], ...] = ()
    speed: float = 1.0
    out_dir: Path = Path("runs/swarm")
    seed: int = 0
    backend: str = "mavsdk"
    autopilot: str = "px4"  # the server's personality: px4 or ardupilot (ArduCopter)
    timeout_s: float | None = None
    px4_ports: bool = False
    on_complete: str = "hold"
    world_hz: float = 10.0
    agent_verbose: int = 1
    progress_tty: bool | None = None
    plots: bool = True
    stop_grace_s: float = 5.0
    agent_extra_args: tuple[str, ...] = ()
    sampled: bool = False
    greedy: bool = False
    #: the live browser page (sitl_bridge.web): None for none, else its TCP port on web_host (0: a free one)
    web_port: int | None = None
    web_host: str = "127.0.0.1"
    #: how much lower the agents' scheduling priority is than the server's (nice increments; 0: the same)
    agent_nice: int = 0
    #: the agents' ``--comm-model`` (None: theirs, ``scenario``); their ``--comm-seed`` is ``seed``
    comm_model: str | None = None
    #: agents started per wave (:mod:`.agent_waves`; 0: all at once, None: its default)
    agent_wave: int | None = None
    #: how the children meet on zenoh (:mod:`.bus_topology`): ``peer`` (the default) or ``router``
    bus: str = "peer"


@dataclass
class _RunState:
    children: ProcessGroupSet
    server: Child
    agents: list[Child]
    stop_reason: str = ""
    crashed: list[int] = field(default_factory=list)
    vehicle_failed: list[int] = field(default_factory=list)
    all_found_wall_s: float | None = None


#: How a run's ``stop_reason`` begins when Ctrl-C / SIGTERM stopped it (:func:`was_interrupted`).
INTERRUPTED = "interrupted"


def was_interrupted(stop_reason: str) -> bool:
    """Whether a run's ``stop_reason`` (``report["run"]["stop_reason"]``) says a signal stopped it:
    the launcher ends its own run on Ctrl-C / SIGTERM, so a caller that runs several (the
    benches) learns from this that it should stop too."""
    return stop_reason.startswith(INTERRUPTED)


def default_timeout_s(scenario: Scenario, speed: float) -> float:
    """The agents' mission limit (episode.max_steps steps) in wall seconds plus start-up."""
    return scenario.episode.max_steps * scenario.space.step_s / speed + STARTUP_ALLOWANCE_S


def _check_policy(config: SwarmConfig, scenario: Scenario) -> str:
    """Resolve and load the policy here, so a wrong one fails before anything starts;
    returns its path (the agents load the same file), or the name of a scripted baseline."""
    from policy.runtime.artifact import resolve_policy_path
    from policy.runtime.loading import load_deployable_policy, policy_kind
    from sitl_bridge.agent.baseline_policy import is_agent_baseline

    if is_agent_baseline(config.policy):
        if config.policy_meta:
            raise ValueError(f"--policy-meta applies to .onnx models only, not to --policy {config.policy}")
        return str(config.policy)
    spec = config.policy or scenario.name
    kind = policy_kind(spec)
    if kind == "npz":
        spec = str(resolve_policy_path(spec))
    elif kind == "onnx":
        spec = str(Path(spec).resolve())
    load_deployable_policy(spec, scenario, dict(config.policy_meta))  # the agents load the same
    return spec


def _server_argv(config: SwarmConfig, n: int, base_port: int, swarm_id: str, epoch: float, zenoh: ZenohArgs,
                 out: Path) -> list[str]:
    return python_module_argv(sitl_argv(
        scenario=config.scenario, vehicles=n, speed=config.speed, base_port=base_port,
        bind_base_port=PX4_BIND_BASE_PORT if config.px4_ports else 0, gcs_bind_base_port=0, swarm_id=swarm_id,
        clock_epoch=epoch, tlog_dir=out / "tlogs", stats_json=out / "stats.json", seed=config.seed,
        world_hz=config.world_hz, autopilot=None if config.autopilot == "px4" else config.autopilot,
        zenoh=zenoh), verbose=1)


def _agent_argv(config: SwarmConfig, uav: int, policy_path: str, port: int, swarm_id: str, epoch: float,
                zenoh: ZenohArgs, out: Path) -> list[str]:
    host = "0.0.0.0" if config.px4_ports else "127.0.0.1"
    return python_module_argv(agent_argv(
        uav=uav, scenario=config.scenario, policy=policy_path, connect=f"udpin://{host}:{port}",
        backend=config.backend, swarm_id=swarm_id, speed=config.speed, clock_epoch=epoch,
        on_complete=config.on_complete, log=out / f"agent{uav}.jsonl", zenoh=zenoh,
        sample_seed=config.seed if config.sampled else None, comm_model=config.comm_model, comm_seed=config.seed,
        brake_accel_m_s2=horizontal_accel_m_s2(config.autopilot),
        extra=(*_mode_args(config), *policy_meta_args(dict(config.policy_meta)), *config.agent_extra_args)),
        verbose=config.agent_verbose)


def _mode_args(config: SwarmConfig) -> tuple[str, ...]:
    """The agents' mode: --sampled (from ``sample_seed``), --greedy, or neither: the policy's
    recommended mode, seeded from the swarm's seed should that be sampling."""
    if config.sampled and config.greedy:
        raise ValueError("--sampled and --greedy exclude each other")
    if config.greedy:
        return ("--greedy",)
    return () if config.sampled else ("--sample-seed", str(config.seed))


class _StopFlag:
    """Ctrl-C / SIGTERM set a flag the supervision loop reads (handlers restored on exit)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_name = ""
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: object) -> None:
        self.signal_name = signal.Signals(signum).name
        self.event.set()

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _summary_outcome(log_path: Path) -> str | None:
    """The outcome an agent's log ends with (its ``summary`` record), None without one (it
    crashed: an uncaught exception also exits 1)."""
    if not log_path.exists():
        return None
    records = read_events(log_path)
    last = records[-1] if records else {}
    return str(last["outcome"]) if last.get("kind") == "summary" and "outcome" in last else None


def _supervise(state: _RunState, watcher: SwarmWatcher, progress: ProgressDisplay, stop: _StopFlag,
               timeout_s: float, n: int) -> None:
    """Watch the children until the run ends (see the module docstring)."""
    start = time.monotonic()
    reported: set[int] = set()
    while True:
        elapsed = time.monotonic() - start
        running = [a for a in state.agents if a.poll() is None]
        snap = watcher.snapshot()
        if state.all_found_wall_s is None and snap.world and snap.world.targets and all(
                t.found for t in snap.world.targets):
            state.all_found_wall_s = elapsed
        progress.update(snap, elapsed, len(running))
        for uav, agent in enumerate(state.agents):
            code = agent.poll()
            if uav in reported or code in (None, 0):
                continue
            reported.add(uav)
            outcome = _summary_outcome(agent.output_path.with_suffix(".jsonl"))
            if code == EXIT_MISSION_UNFINISHED and outcome is not None:  # e.g. its time limit: in order
                log.info("agent %d ended its mission unfinished: %s (%s)", uav, outcome, agent.describe_exit())
            elif code == EXIT_VEHICLE_FAILED:
                state.vehicle_failed.append(uav)
                log.warning("agent %d left the swarm: its vehicle failed (MAV_STATE_EMERGENCY); the others search on",
                            uav)
            else:
                state.crashed.append(uav)
                log.warning("agent %d ended abnormally (%s; output in %s); the other agents fly on",
                            uav, agent.describe_exit(), agent.output_path)
        if not running:
            state.stop_reason = "all agents finished"
        elif state.server.poll() is not None:
            state.stop_reason = f"the server ended ({state.server.describe_exit()}; see {state.server.output_path})"
        elif stop.event.is_set():
            state.stop_reason = f"{INTERRUPTED} ({stop.signal_name})"
        elif elapsed > timeout_s:
            state.stop_reason = f"timeout after {timeout_s:.0f} s"
        if state.stop_reason:
            progress.update(snap, elapsed, len(running), force=True)
            progress.finish()
            return
        stop.event.wait(0.2)


def _agent_results(state: _RunState, out: Path) -> tuple[list[rep.AgentResult], list[list[dict]]]:
    results, logs = [], []
    for uav, agent in enumerate(state.agents):
        path = out / f"agent{uav}.jsonl"
        records = read_events(path) if path.exists() else []
        summary = next((r for r in reversed(records) if r.get("kind") == "summary"), None)
        results.append(rep.AgentResult(uav, agent.describe_exit(), agent.poll(), summary,
                                       stopped_by_launcher=agent.stop_requested))
        logs.append(records)
    return results, logs


def _write_outputs(config: SwarmConfig, scenario: Scenario, n: int, out: Path, state: _RunState,
                   run_info: dict[str, Any]) -> dict[str, Any]:
    messages, refused = rep.read_world_log(out / "world.jsonl")
    stats_path = out / "stats.json"
    stats = json.loads(stats_path.read_text()) if stats_path.exists() else None
    tlogs = [read_tlog(out / "tlogs" / f"vehicle{i + 1}.tlog", i + 1) for i in range(n)
             if (out / "tlogs" / f"vehicle{i + 1}.tlog").exists()]
    agents, agent_logs = _agent_results(state, out)
    report = rep.build_report(scenario_name=scenario.name, n_vehicles=n, messages=messages, world_refused=refused,
                              stats=stats, tlogs=tlogs, agents=agents, agent_logs=agent_logs, run=run_info)
    pictures: list[str] = []
    if config.plots and not plots_available():
        log.warning("matplotlib is not installed: skipping the trajectory pictures "
                    "(pip install 'swarmsearch[plot]' to get them)")
    elif config.plots and messages:
        mpu = scenario.space.meters_per_unit
        sx, sy, sz = scenario.space.size
        lost = f" ({len(report['uav_failures'])} failed)" if report["uav_failures"] else ""
        title = f"{scenario.name}: {report['targets_found']}/{report['targets_total']} targets, {n} UAVs{lost}"
        pictures = [str(p) for p in save_trajectory_plots(messages, n, (sx * mpu, sy * mpu, sz * mpu), out, title,
                                                          failures=report["uav_failures"])]
    report["pictures"] = pictures
    tlog_paths = [out / "tlogs" / f"vehicle{i + 1}.tlog" for i in range(n)]
    rates = [setpoint_rate_hz(p, i + 1) if p.exists() else None for i, p in enumerate(tlog_paths)]
    report["real_time"] = real_time_figures([a.summary for a in agents], rates, run_info.get("processes", {}),
                                            speed=config.speed, server_stats=report.get("server"),
                                            agent_logs=agent_logs)
    report["holds_real_time"] = report["real_time"]["holds_real_time"]
    rep.write_report(out / "report.json", report)
    return report


def run_swarm(config: SwarmConfig) -> dict[str, Any]:
    """Fly the swarm (see the module docstring) and return the report (also in out_dir)."""
    scenario = load_scenario(config.scenario)
    n = config.vehicles if config.vehicles is not None else scenario.n_uav
    check_team_size(n, scenario.n_uav, scenario.name)
    check_open_files(n)
    wave = wave_size(config.agent_wave, n)
    check_topology(config.bus)
    policy_path = _check_policy(config, scenario)
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("report.json", "stats.json", "world.jsonl", *(f"agent{i}.jsonl" for i in range(n))):
        with contextlib.suppress(FileNotFoundError):
            (out / stale).unlink()
    swarm_id = f"swarm-{uuid.uuid4().hex[:12]}"
    page = LivePage(config.web_host, config.web_port) if config.web_port is not None else None  # port in use: here
    base_port = PX4_BASE_PORT if config.px4_ports else free_udp_block(n, "127.0.0.1")
    timeout_s = config.timeout_s if config.timeout_s is not None else default_timeout_s(scenario, config.speed)
    recorder = WorldRecorder(out / "world.jsonl")
    wall0 = time.monotonic()
    bus: SwarmBusSetup | None = None
    try:
        with ProcessGroupSet() as children, _StopFlag() as stop:
            bus = open_swarm_bus(config.bus, swarm_id, recorder, children, out)
            hub, zenoh = bus.hub, bus.child_zenoh
            epoch = time.time()
            run_info: dict[str, Any] = {"swarm_id": swarm_id, "clock_epoch_unix_s": epoch, "speed": config.speed,
                                        "seed": config.seed, "policy": policy_path, "backend": config.backend,
                                        "base_port": base_port, "zenoh_hub": hub, "bus": config.bus,
                                        "timeout_s": timeout_s, "out_dir": str(out)}
            log.info("swarm %s: %d UAVs of '%s' at speed %g; zenoh %s %s", swarm_id, n, scenario.name, config.speed,
                     "router" if bus.router is not None else "hub", hub)
            print(f"swarmsearch swarm: {n} UAVs of '{scenario.name}' at speed {config.speed:g}, swarm id "  # noqa: T201
                  f"{swarm_id}; watch with: swarmsearch view --swarm-id {swarm_id} --zenoh-connect {hub} "
                  f"--scenario {config.scenario}", flush=True)
            if page is not None:
                page.start(bus.watcher, box_m=scenario_box_m(config.scenario), clock_origin_s=epoch, endpoints=hub)
                print(f"swarmsearch swarm: watch in a browser: {page.url}", flush=True)  # noqa: T201
            server = children.start("server", _server_argv(config, n, base_port, swarm_id, epoch, zenoh, out),
                                    out / "sitl.out")
            if wave < n:
                log.info("starting the %d agents in waves of %d", n, wave)
            agents = start_in_waves(
                n, wave,
                lambda i: children.start(f"agent{i}", _agent_argv(config, i, policy_path, base_port + i, swarm_id,
                                                                  epoch, zenoh, out), out / f"agent{i}.out",
                                         nice=config.agent_nice),
                lambda i: out / f"agent{i}.jsonl",
                lambda: server.poll() is None and not stop.event.is_set())
            state = _RunState(children, server, agents)
            with ProcessSampler(lambda: {c.name: c.pid for c in children.children if c.poll() is None}) as sampler:
                _supervise(state, bus.watcher, ProgressDisplay(n, tty=config.progress_tty), stop, timeout_s, n)
            log.info("stopping: %s", state.stop_reason)
            children.stop([a for a in agents if a.poll() is None], grace_s=config.stop_grace_s)
            children.stop([server], grace_s=config.stop_grace_s)
            if bus.router is not None:  # last: the others leave the bus through it
                children.stop([bus.router], grace_s=config.stop_grace_s)
    finally:
        if page is not None:
            page.close()
        if bus is not None:
            bus.watcher.close()
        recorder.close()
    run_info.update(stop_reason=state.stop_reason, wall_s_total=time.monotonic() - wall0,
                    wall_s_to_all_found=state.all_found_wall_s,
                    pids={c.name: c.pid for c in state.children.children}, processes=sampler.figures())
    return _write_outputs(config, scenario, n, out, state, run_info)
