"""A swarm whose parts can be killed, restarted and put behind a lossy relay, one by one.

:class:`FaultSwarm` starts what ``swarmsearch swarm`` starts (one ``swarmsearch sitl`` for
all vehicles, one ``swarmsearch agent`` per UAV, all on one swarm id, clock epoch and zenoh
hub: a :class:`~sitl_bridge.swarm.watch.SwarmWatcher` that records world truth), but each
child separately, so a fault test can SIGKILL an agent or the server and start it again with
the very same arguments. Differences from the launcher, all on purpose:

- the server binds a fixed block of free ports (``--bind-base-port``), so a restarted server
  sits where the agents' links expect it;
- each start of a child writes its own files (``sitl-<k>.out``, ``tlogs-<k>/``,
  ``agent<i>-<k>.jsonl``): a restart never truncates what the killed one left;
- with a :class:`~sitl_bridge.tools.relay.FaultModel` the MAVLink links go through one
  relay process (``python -m sitl_bridge.tools.relay``): the server sends to the relay,
  which forwards to the agents' ``udpin`` ports;
- a liveliness subscriber (:class:`LivelinessLog`) on the hub stamps every token change
  with the wall clock.

Everything runs in its own process group (:class:`~sitl_bridge.swarm.processes.ProcessGroupSet`)
and is stopped, then killed, on :meth:`FaultSwarm.close`.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim.scenario import load_scenario
from sitl_bridge.agent.eventlog import read_events
from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.topics import parse_uav_key, uav_wildcard
from sitl_bridge.swarm.argv import ZenohArgs, agent_argv, sitl_argv
from sitl_bridge.swarm.ports import free_tcp_port, free_udp_block
from sitl_bridge.swarm.processes import Child, ProcessGroupSet, python_module_argv
from sitl_bridge.swarm.watch import SwarmWatcher, WorldRecorder
from sitl_bridge.tools.relay import FaultModel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FaultSwarmConfig:
    """One fault run. ``speed``: simulated seconds per wall second. ``max_mission_s``: the
    agents' search limit in swarm seconds (generous: faults cost time)."""

    out_dir: Path
    policy: str
    scenario: str = "paper"
    speed: float = 4.0
    seed: int = 0
    backend: str = "mavsdk"
    max_mission_s: float = 400.0
    world_hz: float = 10.0
    relay: FaultModel | None = None
    relay_seed: int = 0
    agent_extra: tuple[str, ...] = ()


class LivelinessLog:
    """(wall monotonic s, uav, alive) of every liveliness change seen through ``config``."""

    def __init__(self, swarm_id: str, config: Any) -> None:
        import zenoh

        self.events: list[tuple[float, int, bool]] = []
        self._lock = threading.Lock()
        self._session = zenoh.open(config)
        self._sub = self._session.liveliness().declare_subscriber(uav_wildcard(swarm_id, "alive"), self._on,
                                                                  history=True)

    def _on(self, sample: Any) -> None:
        import zenoh

        try:
            _, uav, _ = parse_uav_key(str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            self.events.append((time.monotonic(), uav, sample.kind == zenoh.SampleKind.PUT))

    def first(self, uav: int, alive: bool, after_s: float) -> float | None:
        """Wall time of the first change of ``uav`` to ``alive`` after ``after_s``."""
        with self._lock:
            return next((t for t, u, a in self.events if u == uav and a == alive and t >= after_s), None)

    def close(self) -> None:
        self._sub.undeclare()
        self._session.close()


@dataclass
class _Starts:
    server: list[Child] = field(default_factory=list)
    agents: dict[int, list[Child]] = field(default_factory=dict)


class FaultSwarm:
    """See the module docstring. A context manager; :meth:`open` starts only the hub."""

    def __init__(self, config: FaultSwarmConfig) -> None:
        self.config = config
        self.scenario = load_scenario(config.scenario)
        self.n = self.scenario.n_uav
        self.out = Path(config.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.swarm_id = f"faults-{uuid.uuid4().hex[:12]}"
        self.agent_base = free_udp_block(self.n, "127.0.0.1")
        self.bind_base = free_udp_block(self.n, "127.0.0.1")
        self.relay_base = free_udp_block(self.n, "127.0.0.1") if config.relay is not None else None
        self.epoch = time.time()
        self.children = ProcessGroupSet()
        self.starts = _Starts()
        self.relay: Child | None = None
        self.hub = ""
        self.watcher: SwarmWatcher | None = None
        self.liveliness: LivelinessLog | None = None
        self._recorder: WorldRecorder | None = None

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> FaultSwarm:
        self._recorder = WorldRecorder(self.out / "world.jsonl")
        self.hub = f"tcp/127.0.0.1:{free_tcp_port()}"
        conf = zenoh_config(listen=[self.hub], multicast_scouting=False, lease_s=1.0)
        self.watcher = SwarmWatcher(self.swarm_id, config=conf, on_world=self._recorder).open()
        self.liveliness = LivelinessLog(self.swarm_id, zenoh_config(connect=[self.hub], multicast_scouting=False,
                                                                    lease_s=1.0))
        if self.config.relay is not None:
            self._start_relay()
        return self

    def close(self) -> None:
        """Stop every child (SIGINT, SIGTERM, SIGKILL to each process group), then the hub."""
        try:
            self.children.stop(grace_s=3.0)
        finally:
            for part in (self.liveliness, self.watcher, self._recorder):
                if part is not None:
                    part.close()

    def __enter__(self) -> FaultSwarm:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ children
    def _start_relay(self) -> None:
        model = self.config.relay
        assert model is not None and self.relay_base is not None
        argv = [python_module_argv([])[0], "-m", "sitl_bridge.tools.relay",
                "--listen", f"127.0.0.1:{self.relay_base}", "--forward", f"127.0.0.1:{self.agent_base}",
                "--links", str(self.n), "--loss", repr(model.loss), "--jitter-ms", repr(model.jitter_ms),
                "--dist", model.dist, "--seed", str(self.config.relay_seed),
                "--stats-json", str(self.out / "relay.json")]
        if model.delay_ms is not None:
            argv += ["--delay-ms", repr(model.delay_ms)]
        self.relay = self.children.start("relay", argv, self.out / "relay.out")

    def server_argv(self, tlog_dir: Path, stats: Path) -> list[str]:
        c = self.config
        send_base = self.relay_base if self.relay_base is not None else self.agent_base
        return python_module_argv(sitl_argv(
            scenario=c.scenario, speed=c.speed, base_port=send_base, bind_host="127.0.0.1",
            bind_base_port=self.bind_base, gcs_bind_base_port=0, swarm_id=self.swarm_id, clock_epoch=self.epoch,
            tlog_dir=tlog_dir, stats_json=stats, seed=c.seed, world_hz=c.world_hz,
            zenoh=ZenohArgs.via_hub(self.hub)), verbose=1)

    def agent_argv(self, uav: int, log_path: Path) -> list[str]:
        c = self.config
        return python_module_argv(agent_argv(
            uav=uav, scenario=c.scenario, policy=c.policy, connect=f"udpin://127.0.0.1:{self.agent_base + uav}",
            backend=c.backend, swarm_id=self.swarm_id, speed=c.speed, clock_epoch=self.epoch,
            max_mission_s=c.max_mission_s, log=log_path, zenoh=ZenohArgs.via_hub(self.hub),
            extra=c.agent_extra), verbose=1)

    def start_server(self) -> Child:
        k = len(self.starts.server)
        child = self.children.start(f"server-{k}", self.server_argv(self.tlog_dir(k), self.out / f"stats-{k}.json"),
                                    self.out / f"sitl-{k}.out")
        self.starts.server.append(child)
        return child

    def start_agent(self, uav: int) -> Child:
        runs = self.starts.agents.setdefault(uav, [])
        k = len(runs)
        child = self.children.start(f"agent{uav}-{k}", self.agent_argv(uav, self.agent_log(uav, k)),
                                    self.out / f"agent{uav}-{k}.out")
        runs.append(child)
        return child

    def start_all(self) -> None:
        self.start_server()
        for uav in range(self.n):
            self.start_agent(uav)

    @staticmethod
    def kill(child: Child) -> float:
        """SIGKILL ``child``'s process group; returns the wall (monotonic) time it was sent."""
        at = time.monotonic()
        child.signal_group(signal.SIGKILL)
        child.process.wait(10)
        return at

    # ------------------------------------------------------------------ what it wrote
    def tlog_dir(self, server_start: int) -> Path:
        return self.out / f"tlogs-{server_start}"

    def tlog_path(self, server_start: int, uav: int) -> Path:
        return self.tlog_dir(server_start) / f"vehicle{uav + 1}.tlog"

    def agent_log(self, uav: int, start: int) -> Path:
        return self.out / f"agent{uav}-{start}.jsonl"

    def agent_records(self, uav: int, start: int) -> list[dict[str, Any]]:
        path = self.agent_log(uav, start)
        return read_events(path) if path.exists() else []

    def agent(self, uav: int, start: int = -1) -> Child:
        return self.starts.agents[uav][start]

    def all_agents(self) -> list[Child]:
        return [c for runs in self.starts.agents.values() for c in runs]

    def swarm_time(self, wall_unix_s: float) -> float:
        """The swarm clock at Unix time ``wall_unix_s`` (as every child computes it)."""
        return self.epoch + (wall_unix_s - self.epoch) * self.config.speed
