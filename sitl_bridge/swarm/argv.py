"""The argument lists of ``swarmsearch sitl`` and ``swarmsearch agent``, written in one place.

Whoever starts a server or agents as child processes (the swarm launcher, the fault-test
harness, the benchmarks, the fuzzer) builds their arguments here, so a renamed or new flag is
changed once. Every builder returns the arguments after ``swarmsearch`` (``["sitl", ...]``);
wrap them with :func:`sitl_bridge.swarm.processes.python_module_argv` to run them with this
interpreter. A value left None (or False) leaves its flag out: the command's default holds.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

Value = str | int | float | bool | Path | None


def _flags(pairs: Iterable[tuple[str, Value]]) -> list[str]:
    """``[("--speed", 4.0), ("--dry-run", True), ("--log", None)]`` -> ``["--speed", "4.0", "--dry-run"]``."""
    out: list[str] = []
    for flag, value in pairs:
        if value is None or value is False:
            continue
        if value is True:
            out.append(flag)
        else:
            out += [flag, repr(value) if isinstance(value, float) else str(value)]
    return out


@dataclass(frozen=True)
class ZenohArgs:
    """The zenoh options of a child (:mod:`sitl_bridge.commands.zenoh_options`)."""

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast_scouting: bool = True
    config_file: Path | str | None = None

    @classmethod
    def via_hub(cls, hub: str) -> ZenohArgs:
        """Connect to the launcher's ``hub`` endpoint, listen on a free loopback port, no
        scouting: children of one run meet only each other."""
        return cls(connect=(hub,), listen=("tcp/127.0.0.1:0",), multicast_scouting=False)

    def argv(self) -> list[str]:
        out = _flags([("--zenoh-config", self.config_file)])
        for endpoint in self.connect:
            out += ["--zenoh-connect", endpoint]
        for endpoint in self.listen:
            out += ["--zenoh-listen", endpoint]
        if not self.multicast_scouting:
            out.append("--no-multicast-scouting")
        return out


def sitl_argv(*, scenario: str, vehicles: int | None = None, speed: float | None = None,
              base_port: int | None = None, target_host: str | None = None, bind_host: str | None = None,
              bind_base_port: int | None = None, gcs_bind_base_port: int | None = None,
              swarm_id: str | None = None, clock_epoch: float | None = None, seed: int | None = None,
              world_hz: float | None = None, rate_hz: float | None = None, ready_after: float | None = None,
              tlog_dir: Path | None = None, stats_json: Path | None = None, duration: float | None = None,
              no_obstacles: bool = False, autopilot: str | None = None, zenoh: ZenohArgs | None = None,
              extra: Sequence[str] = ()) -> list[str]:
    """``sitl ...``: the simulated autopilots (see ``swarmsearch sitl --help`` for each flag)."""
    return ["sitl", *_flags([
        ("--scenario", scenario), ("--vehicles", vehicles), ("--speed", speed), ("--base-port", base_port),
        ("--target-host", target_host), ("--bind-host", bind_host), ("--bind-base-port", bind_base_port),
        ("--gcs-bind-base-port", gcs_bind_base_port), ("--swarm-id", swarm_id), ("--clock-epoch", clock_epoch),
        ("--seed", seed), ("--world-hz", world_hz), ("--rate-hz", rate_hz), ("--ready-after", ready_after),
        ("--tlog-dir", tlog_dir), ("--stats-json", stats_json), ("--duration", duration),
        ("--no-obstacles", no_obstacles), ("--autopilot", autopilot)]), *(zenoh.argv() if zenoh else ()), *extra]


def agent_argv(*, uav: int, scenario: str, policy: str | None = None, connect: str | None = None,
               backend: str | None = None, swarm_id: str | None = None, speed: float | None = None,
               clock_epoch: float | None = None, on_complete: str | None = None, max_mission_s: float | None = None,
               sample_seed: int | None = None, log: Path | None = None, dry_run: bool = False,
               comm_model: str | None = None, comm_seed: int | None = None,
               brake_accel_m_s2: float | None = None,
               zenoh: ZenohArgs | None = None, extra: Sequence[str] = ()) -> list[str]:
    """``agent ...``: one UAV's agent (see ``swarmsearch agent --help``); ``sample_seed`` given
    means ``--sampled`` with that seed."""
    return ["agent", *_flags([
        ("--uav", uav), ("--scenario", scenario), ("--policy", policy), ("--connect", connect),
        ("--backend", backend), ("--swarm-id", swarm_id), ("--speed", speed), ("--clock-epoch", clock_epoch),
        ("--on-complete", on_complete), ("--max-mission-s", max_mission_s), ("--log", log),
        ("--sampled", sample_seed is not None), ("--sample-seed", sample_seed), ("--dry-run", dry_run),
        ("--comm-model", comm_model), ("--comm-seed", comm_seed), ("--brake-accel", brake_accel_m_s2)]),
        *(zenoh.argv() if zenoh else ()), *extra]


def policy_meta_args(fields: Mapping[str, str]) -> list[str]:
    """Contract metadata (:func:`policy.runtime.contract.parse_contract_fields`'s form) as the
    agent's ``--policy-meta KEY=VALUE,...`` arguments; [] when empty. Empty values (continuous
    ``n_actions``, any-team ``n_agents``) are written as ``none`` and ``any``, which parse back."""
    if not fields:
        return []
    items = [f"{key.removeprefix('swarmsearch.')}={value or ('none' if key.endswith('n_actions') else 'any')}"
             for key, value in fields.items()]
    return ["--policy-meta", ",".join(items)]
