"""How the children of one swarm run meet on zenoh: peer to peer (the default) or through a router.

``peer``: the launcher's watcher session is the hub: it listens on a free loopback TCP port,
every child (server, agents) connects to it with multicast scouting off and listens on a free
port of its own, and zenoh's gossip links the children to each other directly. Every agent then
keeps a link to every other process: at 32 UAVs 31 links each with their keep-alives, and each
team message is sent 31 times by its agent (about 2.9 % of a core per agent in zenoh's threads,
README: "whole swarm per team size").

``router``: the launcher starts ``swarmsearch router`` (zenoh's own router mode) on a free
loopback port as one more child, and every child and the watcher open client sessions to it
(``sitl_bridge/configs/agent-via-router.json5``: mode client, no scouting, a 2 s lease), as a
multi-host swarm through a router does (README: "Several machines: a zenoh router"). Each
agent keeps one link and sends each message once; the router fans them out. The agents, their
processes and their messages are the same; only zenoh's topology differs.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from sitl_bridge.bus.config import BusError, zenoh_config
from sitl_bridge.swarm.argv import ZenohArgs
from sitl_bridge.swarm.ports import free_tcp_port
from sitl_bridge.swarm.processes import Child, ProcessGroupSet, python_module_argv
from sitl_bridge.swarm.watch import SwarmWatcher, WorldRecorder

log = logging.getLogger(__name__)

#: ``--bus`` values of ``swarmsearch swarm`` and ``swarmsearch bench swarm``
BUS_TOPOLOGIES = ("peer", "router")
BUS_HELP = ("how the processes meet on zenoh: 'peer' (the default) links every agent to every other directly, "
            "as a real swarm's radios do; 'router' starts a zenoh router (swarmsearch router) on loopback and "
            "every process connects to it as a client, one link each: far less of zenoh's CPU per agent in a "
            "large swarm on one machine (sitl_bridge/swarm/bus_topology.py)")
#: the client configuration every child and the watcher open through the router
CLIENT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "agent-via-router.json5"
#: wall seconds a started router has to say it is listening
ROUTER_START_S = 30.0


@dataclass
class SwarmBusSetup:
    """The run's bus: the launcher's ``watcher`` (open), the endpoint children and viewers
    connect to (``hub``), the zenoh options every child gets, and the router child (None: peer)."""

    watcher: SwarmWatcher
    hub: str
    child_zenoh: ZenohArgs
    router: Child | None = None


def check_topology(topology: str) -> None:
    """ValueError naming the choices when ``topology`` is not one of :data:`BUS_TOPOLOGIES`."""
    if topology not in BUS_TOPOLOGIES:
        raise ValueError(f"unknown bus topology {topology!r}: choose one of {', '.join(BUS_TOPOLOGIES)}")


def open_swarm_bus(topology: str, swarm_id: str, recorder: WorldRecorder, children: ProcessGroupSet,
                   out: Path, attempts: int = 3) -> SwarmBusSetup:
    """Open the run's bus in ``topology`` (module docstring); a router's output goes to
    ``out/router.out``. BusError when the hub or the router cannot be opened."""
    check_topology(topology)
    if topology == "router":
        return _through_router(swarm_id, recorder, children, out)
    last: Exception | None = None
    for _ in range(attempts):
        endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        conf = zenoh_config(listen=[endpoint], multicast_scouting=False)
        try:
            watcher = SwarmWatcher(swarm_id, config=conf, on_world=recorder).open()
        except BusError as exc:  # the port was taken in between: try another
            last = exc
            continue
        return SwarmBusSetup(watcher, endpoint, ZenohArgs.via_hub(endpoint))
    raise BusError(f"cannot open the swarm's zenoh hub: {last}")


def _through_router(swarm_id: str, recorder: WorldRecorder, children: ProcessGroupSet, out: Path) -> SwarmBusSetup:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    output = out / "router.out"
    router = children.start("router", python_module_argv(["router", "--zenoh-listen", endpoint]), output)
    deadline = time.monotonic() + ROUTER_START_S
    while "listening" not in (output.read_text(errors="replace") if output.exists() else ""):
        if router.poll() is not None:
            tail = output.read_text(errors="replace").strip().splitlines()[-1:] if output.exists() else []
            raise BusError(f"the swarm's zenoh router exited ({router.describe_exit()}): "
                           f"{tail[0] if tail else 'no output'} (see {output})")
        if time.monotonic() > deadline:
            raise BusError(f"the swarm's zenoh router did not listen on {endpoint} within {ROUTER_START_S:.0f} s "
                           f"(see {output})")
        time.sleep(0.05)
    conf = zenoh_config(config_file=CLIENT_CONFIG, connect=[endpoint])
    watcher = SwarmWatcher(swarm_id, config=conf, on_world=recorder).open()
    log.info("swarm bus through the zenoh router at %s", endpoint)
    return SwarmBusSetup(watcher, endpoint, ZenohArgs(connect=(endpoint,), multicast_scouting=False,
                                                      config_file=CLIENT_CONFIG), router)
