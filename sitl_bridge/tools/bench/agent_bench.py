"""``swarmsearch bench agent``: the deployed agent's figures (issue 4).

Three parts, each a real run (no mocks):

1. **Stream** (always): the autopilot server with one vehicle and the real agent process for
   UAV 0 (through :func:`sitl_bridge.swarm.launcher.run_swarm`), flown in real time for
   ``--seconds`` of search. UAV 0 alone cannot find the whole team's targets, so it searches
   until the limit. From the agent's summary record: decision latency (radar and team input to
   setpoint out) p50/p99, peak resident memory (``rss_mb``, the agent's own ``VmHWM``,
   :func:`sitl_bridge.procfs.own_peak_rss_mb`),
   whether torch was imported, and ``search_cpu_fraction`` (the agent's CPU time over wall time
   while it searched, 1.0 = one core). The bench also samples the agent process from outside once a
   second (psutil): its peak RSS, USS (pages no other process maps) and PSS (shared pages
   divided among the processes mapping them), so a swarm's memory on one machine can be
   added up. From the vehicle's tlog: the rate of SET_POSITION_TARGET_LOCAL_NED arriving at
   the vehicle and the longest gap between two of them while the agent commanded.
   ``memory_breakdown``: the agent's parts loaded one after another in a fresh interpreter
   (:mod:`sitl_bridge.tools.bench.agent_memory`), where the memory goes.
2. **Tracking** (``--tracking-runs``): RMSE and NEES of the obstacle tracker on the scenario's
   moving obstacle (:func:`sitl_bridge.tools.bench.tracking_bench.tracking_bench`).
3. **Sim-to-SITL gap** (``--gap-runs N``, off by default: minutes): N seeded missions of the
   full team against the server at ``--speed``, against the same policy on the same scenario in
   the environment (:data:`ENV_REFERENCE_EPISODES` seeded episodes): success rate (the
   missions' with its Wilson 95 % interval, the environment's, and the gap in points) and mean
   time to find every target (their ratio).

Ctrl-C or SIGTERM stops the whole bench (each mission's launcher stops its swarm in order): the
result then holds what was measured before, says ``"interrupted": true`` (the gap's own figures
over the missions completed, without the environment's reference), and the exit status is 130.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from sitl_bridge.agent.config import AGENT_BASELINES
from sitl_bridge.swarm.proc_sampler import ProcessSampler
from sitl_bridge.tools.bench.swarm_bench import EXIT_INTERRUPTED

HELP = "agent figures: decision latency, memory, setpoint stream, tracking, sim-to-SITL gap"
DESCRIPTION = """Measure the deployed agent: one real agent process against the simulated autopilot
(latency, memory, torch, setpoint stream), the tracker on the moving obstacle, and optionally the
sim-to-SITL gap over seeded full-team missions.

examples:
  swarmsearch bench agent --json                          # 60 s stream, 50 tracking runs
  swarmsearch bench agent --policy paper.onnx --seconds 20 --tracking-runs 0 --json   # an ONNX agent's memory
  swarmsearch bench agent --seconds 300 --json            # the 5-minute setpoint-stream figure
  swarmsearch bench agent --gap-runs 20 --speed 4 --json  # sim-to-SITL gap over 20 missions
  swarmsearch bench agent --scenario moving-targets --policy bayes-search --tracking-runs 0 --json
                                                          # a scripted baseline against its decision budget

The stream's decision latency is set against the budget, one decision period (the scenario's
step_s at speed 1: decision_budget_ms); a decision over it is refused and held
(policy_refusals)."""

log = logging.getLogger(__name__)
SETPOINT_MSGID = 84  # SET_POSITION_TARGET_LOCAL_NED
#: Seeded episodes of the same policy in the environment that the gap runs are set against.
ENV_REFERENCE_EPISODES = 1000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper", help="scenario with a shipped policy (default paper)")
    parser.add_argument("--policy", default=None,
                        help="policy name, .npz or .onnx path, or a scripted baseline "
                        f"({', '.join(AGENT_BASELINES)}) (default: the scenario's name)")
    parser.add_argument("--backend", choices=("mavsdk", "pymavlink"), default="mavsdk",
                        help="the agent's MAVLink backend (default mavsdk)")
    parser.add_argument("--seconds", type=float, default=60.0, help="search seconds of the stream run (default 60)")
    parser.add_argument("--tracking-runs", type=int, default=50, help="seeded tracker runs (default 50; 0 skips)")
    parser.add_argument("--gap-runs", type=int, default=0, help="seeded full-team missions for the gap (default 0)")
    parser.add_argument("--speed", type=float, default=4.0, help="server speed for the gap missions (default 4)")
    parser.add_argument("--out", type=Path, default=None, help="keep the runs' files here (default: a temp dir)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def setpoint_stream(tlog_path: Path, sysid: int) -> dict[str, float]:
    """Rate (Hz) and longest gap (ms) of setpoints received by vehicle ``sysid`` in its tlog."""
    from sitl_bridge.swarm.tlogs import iter_frames

    times = np.array([t for t, src, msgid, _ in iter_frames(tlog_path.read_bytes())
                      if msgid == SETPOINT_MSGID and src != sysid])
    if times.size < 2:
        return {"setpoint_rate_hz": 0.0, "setpoint_max_gap_ms": float("inf"), "setpoints": int(times.size),
                "stream_s": 0.0}
    span = float(times[-1] - times[0])
    return {"setpoint_rate_hz": (times.size - 1) / span, "setpoint_max_gap_ms": float(np.diff(times).max() * 1e3),
            "setpoints": int(times.size), "stream_s": span}


def _agent_pids() -> dict[str, int]:
    """This process's ``swarmsearch agent`` descendants, by pid."""
    import psutil

    out: dict[str, int] = {}
    for child in psutil.Process().children(recursive=True):
        try:
            argv = child.cmdline()
        except psutil.Error:  # ended between the listing and the read
            continue
        if "agent" in argv and "--uav" in argv:
            out[str(child.pid)] = child.pid
    return out


class AgentMemorySampler(ProcessSampler):
    """Peak RSS, USS and PSS (MB) of this process's child agent processes (``swarmsearch agent``),
    sampled once every ``period_s`` on :class:`ProcessSampler`'s thread while the context is open."""

    def __init__(self, period_s: float = 1.0) -> None:
        super().__init__(_agent_pids, period_s)
        self.peak_mb = {"rss": 0.0, "uss": 0.0, "pss": 0.0}

    def __enter__(self) -> AgentMemorySampler:
        super().__enter__()
        return self

    def sample_once(self) -> None:
        import psutil

        for pid in self._pids().values():
            try:
                info = psutil.Process(pid).memory_full_info()
            except psutil.Error:  # ended between the listing and the read
                continue
            for key in self.peak_mb:
                self.peak_mb[key] = max(self.peak_mb[key], getattr(info, key) / 2**20)


def _stream_run(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    from sim.scenario import load_scenario
    from sitl_bridge.agent.eventlog import read_events
    from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm

    config = SwarmConfig(scenario=args.scenario, vehicles=1, policy=args.policy, speed=1.0, out_dir=out,
                         backend=args.backend, plots=False, progress_tty=False, timeout_s=args.seconds + 120.0,
                         agent_extra_args=("--max-mission-s", f"{args.seconds:g}"))
    with AgentMemorySampler() as sampler:
        report = run_swarm(config)
    if _interrupted(report):
        return {"interrupted": True, "stop_reason": report["run"]["stop_reason"]}
    summary = next(r for r in reversed(read_events(out / "agent0.jsonl")) if r.get("kind") == "summary")
    return {"latency_ms_p50": summary["latency_ms_p50"], "latency_ms_p99": summary["latency_ms_p99"],
            "rss_mb": summary["rss_peak_mb"], "sampled_peak_rss_mb": round(sampler.peak_mb["rss"], 1),
            "sampled_peak_uss_mb": round(sampler.peak_mb["uss"], 1),
            "sampled_peak_pss_mb": round(sampler.peak_mb["pss"], 1), "torch_imported": summary["torch_imported"],
            "search_cpu_fraction": summary.get("search_cpu_fraction"),
            "decisions": summary["steps"], "watchdog_stops": summary.get("watchdog_stops", 0),
            "policy_refusals": summary.get("policy_refusals", 0),
            "decision_budget_ms": load_scenario(args.scenario).space.step_s * 1e3,  # speed 1
            **setpoint_stream(out / "tlogs" / "vehicle1.tlog", 1)}


def _env_reference(scenario_name: str, policy: str | None, episodes: int) -> dict[str, float]:
    """The same policy in the environment over ``episodes`` seeded episodes (seed 0): its
    success rate and mean time to find every target (seconds of swarm time)."""
    from policy.baselines.base import Controller
    from policy.baselines.registry import get_baseline
    from policy.evaluate import evaluate
    from policy.policy_controller import RuntimeController
    from sim.scenario import load_scenario
    from sitl_bridge.agent.baseline_policy import is_agent_baseline

    scenario = load_scenario(scenario_name)

    def controller() -> Controller:
        if is_agent_baseline(policy):  # the same baseline in the environment
            return get_baseline(str(policy), scenario, 0)
        return RuntimeController.from_file(policy or scenario.name, scenario)

    summary = evaluate(scenario, controller, episodes=episodes, seed=0).summary
    steps = summary["mean_steps_to_find_all"]
    return {"success_rate": float(summary["success_rate"]),
            "time_to_find_all_s": float("nan") if steps is None else float(steps) * scenario.space.step_s}


def _interrupted(report: dict[str, Any]) -> bool:
    """Whether ``run_swarm`` stopped on Ctrl-C / SIGTERM (its handler ends the mission, not the bench)."""
    from sitl_bridge.swarm.launcher import was_interrupted

    return was_interrupted(str(report["run"]["stop_reason"]))


def _gap_runs(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The gap missions, seed 0, 1, ...; Ctrl-C / SIGTERM during one ends the loop there: the
    figures are over the missions completed before it, and say ``"interrupted": true``."""
    from sitl_bridge.swarm.launcher import SwarmConfig, run_swarm

    times, successes, collisions, latencies = [], [], [], []
    interrupted = False
    for seed in range(args.gap_runs):
        report = run_swarm(SwarmConfig(scenario=args.scenario, policy=args.policy, speed=args.speed, seed=seed,
                                       out_dir=out / f"gap{seed}", plots=False, progress_tty=False))
        if _interrupted(report):
            interrupted = True
            log.warning("bench agent interrupted during gap mission %d: %d missions not flown", seed,
                        args.gap_runs - seed - 1)
            break
        successes.append(bool(report["success"]))
        collisions.append(int(report["collisions"]))
        if report.get("search_time_to_find_all_s") is not None:
            times.append(float(report["search_time_to_find_all_s"]))
        if report.get("latency_ms_p99_max") is not None:
            latencies.append(float(report["latency_ms_p99_max"]))
        log.info("gap run %d: success=%s time=%s", seed, report["success"], report.get("search_time_to_find_all_s"))
    from policy.evaluate import wilson_interval

    sitl_s = float(np.mean(times)) if times else float("nan")
    success = float(np.mean(successes)) if successes else float("nan")
    if interrupted:  # stop at once: the environment's 1000 episodes take minutes for some policies
        return {"runs": len(successes), "interrupted": True, "success_rate": success,
                "collisions": int(sum(collisions)), "sitl_mean_time_to_find_all_s": sitl_s}
    env = _env_reference(args.scenario, args.policy, episodes=ENV_REFERENCE_EPISODES)
    return {"runs": len(successes), "interrupted": False, "success_rate": success,
            "success_ci95": list(wilson_interval(int(sum(successes)), len(successes))),
            "env_success_rate": env["success_rate"], "env_episodes": ENV_REFERENCE_EPISODES,
            "success_gap_points": 100.0 * (success - env["success_rate"]), "collisions": int(sum(collisions)),
            "sitl_mean_time_to_find_all_s": sitl_s, "env_mean_time_to_find_all_s": env["time_to_find_all_s"],
            "time_ratio": sitl_s / env["time_to_find_all_s"],
            "agents_latency_ms_p99_max": max(latencies) if latencies else None}


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.tools.bench.agent_memory import measure_in_subprocess
    from sitl_bridge.tools.bench.tracking_bench import tracking_bench

    # run_swarm prints its one-line banner on stdout: keep stdout for the result alone
    with tempfile.TemporaryDirectory(prefix="bench-agent-") as tmp, contextlib.redirect_stdout(sys.stderr):
        out = args.out or Path(tmp)
        result: dict[str, Any] = {"scenario": args.scenario, "policy": args.policy, "backend": args.backend,
                                  "stream_seconds_requested": args.seconds}
        result.update(_stream_run(args, out / "stream"))
        if not result.get("interrupted"):
            result["memory_breakdown"] = measure_in_subprocess(args.policy, args.backend, args.scenario)
            if args.tracking_runs > 0:
                result["tracking"] = tracking_bench(args.scenario, n_runs=args.tracking_runs, seed=0)
            if args.gap_runs > 0:
                result["gap"] = _gap_runs(args, out)
                result["interrupted"] = result["gap"]["interrupted"]
    if args.json:
        print(json.dumps(result, default=float))  # noqa: T201
    else:
        for key, value in result.items():
            print(f"{key:28s} {value}")  # noqa: T201
    return EXIT_INTERRUPTED if result.get("interrupted") else 0
