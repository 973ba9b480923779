"""Child processes of a swarm run, each in its own process group, stopped without leftovers.

Each child is ``python -m sitl_bridge ...`` started with ``start_new_session=True``: it leads
its own process group, so a Ctrl-C typed at the launcher's terminal reaches only the
launcher, which then stops the children in order, and a stop signal sent to the group
reaches anything a child started. Stopping: SIGINT (the agents hold and leave the bus, the
server writes its statistics), then SIGTERM, then SIGKILL to the whole group, each after a
grace period.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)


@dataclass
class Child:
    """One started child: its name, command line, process and output file."""

    name: str
    argv: list[str]
    process: subprocess.Popen
    output_path: Path
    started_s: float
    _output: IO[bytes] | None = field(default=None, repr=False)
    stop_requested: bool = False

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        """Exit code (negative: killed by that signal) or None while running."""
        return self.process.poll()

    def describe_exit(self) -> str:
        code = self.process.returncode
        if code is None:
            return "running"
        if code < 0:
            with contextlib.suppress(ValueError):
                return f"killed by {signal.Signals(-code).name}"
            return f"killed by signal {-code}"
        return f"exit code {code}"

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the child's process group (nothing if it is gone)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, sig)

    def close_output(self) -> None:
        if self._output is not None:
            self._output.close()
            self._output = None


def python_module_argv(args: Sequence[str], verbose: int = 1) -> list[str]:
    """``[python, -m, sitl_bridge, (-v...), *args]`` with this interpreter."""
    flags = ["-" + "v" * verbose] if verbose > 0 else []
    return [sys.executable, "-m", "sitl_bridge", *flags, *args]


def _lower_priority(pid: int, nice: int, name: str) -> None:
    """Lower process ``pid``'s scheduling priority by ``nice`` (see :meth:`ProcessGroupSet.start`).

    Each child starts its own session, and Linux with ``sched_autogroup_enabled`` schedules
    each session as one group with a fair share of the CPU whatever its threads' nice values:
    a process's nice only ranks it within its own session. So the session's group is niced
    too (``/proc/<pid>/autogroup``, raising a nice needs no privilege), and the process's
    main thread, for kernels without autogroups; its threads, all started later, inherit it."""
    try:
        os.setpriority(os.PRIO_PROCESS, pid, os.getpriority(os.PRIO_PROCESS, 0) + nice)
        autogroup = Path(f"/proc/{pid}/autogroup")
        if autogroup.exists():
            own = Path("/proc/self/autogroup").read_text().split()
            base = int(own[-1]) if own and own[-1].lstrip("-").isdigit() else 0
            autogroup.write_text(str(min(base + nice, 19)))
    except OSError as exc:  # the child may already be gone; its exit is reported as any other
        log.debug("could not lower the priority of %s: %s", name, exc)


class ProcessGroupSet:
    """The children of one run (see the module docstring). A context manager: leaving it
    stops whatever still runs."""

    def __init__(self) -> None:
        self.children: list[Child] = []

    def start(self, name: str, argv: Sequence[str], output_path: Path, env: dict[str, str] | None = None,
              nice: int = 0) -> Child:
        """Start ``argv`` with stdout and stderr going to ``output_path``; ``nice`` > 0 lowers
        its scheduling priority by that much (Linux nice increments; set on its main thread
        the moment it starts, before its interpreter has started any thread, so every thread it
        starts inherits it; where that is refused it runs at the launcher's priority)."""
        output_path.parent.mkdir(parents=True, exist_ok=True)
        out = open(output_path, "wb")  # noqa: SIM115 - closed in Child.close_output
        try:
            process = subprocess.Popen(list(argv), stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                       start_new_session=True, env=env)
        except BaseException:
            out.close()
            raise
        if nice > 0:
            _lower_priority(process.pid, nice, name)
        child = Child(name, list(argv), process, output_path, time.monotonic(), out)
        self.children.append(child)
        log.info("started %s (pid %d): %s", name, process.pid, " ".join(argv))
        return child

    def running(self) -> list[Child]:
        return [c for c in self.children if c.poll() is None]

    def stop(self, children: Sequence[Child] | None = None, grace_s: float = 5.0) -> None:
        """Stop ``children`` (default: all): SIGINT, then SIGTERM, then SIGKILL, each after
        ``grace_s`` (SIGKILL waits at most 5 s more). The process groups are always signalled
        at the end too, so nothing a child started survives it."""
        targets = list(self.children if children is None else children)
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, grace_s), (signal.SIGKILL, 5.0)):
            alive = [c for c in targets if c.poll() is None]
            if not alive:
                break
            for child in alive:
                child.stop_requested = True
                child.signal_group(sig)
            self._wait(alive, wait_s)
        for child in targets:
            child.signal_group(signal.SIGKILL)  # leftovers of the group, if any
            child.close_output()

    @staticmethod
    def _wait(children: Sequence[Child], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for child in children:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(max(0.0, deadline - time.monotonic()))

    def __enter__(self) -> ProcessGroupSet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop(grace_s=2.0)
