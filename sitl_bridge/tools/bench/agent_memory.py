"""Where an agent process's memory goes: its parts loaded one after another in a fresh interpreter.

``python -m sitl_bridge.tools.bench.agent_memory --policy P --backend B`` prints one JSON object:
for each stage, in the order the agent loads them, the process's resident set (RSS) and unique
set (USS: pages no other process maps) after the stage and the growth the stage caused, in MB
(2**20 bytes). RSS counts the shared libraries' pages this process touched (the same file pages
serve every agent on the machine); USS only what this process alone holds. The stages:

=============  ====================================================================
interpreter    Python, this module, psutil
numpy          numpy
tracker        the obstacle tracker: filterpy's Kalman filters and the scipy parts it
               calls (scipy.linalg, scipy.special, scipy.optimize's assignment), without what
               filterpy and scipy import that it never calls
               (:mod:`sitl_bridge.tracking.lean_imports`: filterpy.stats and scipy.stats,
               the rest of scipy.optimize, numpy.testing, numpy.f2py)
agent code     the agent command and its runner (sitl_bridge, sim)
policy         the policy loaded and checked against the scenario, one decision made
               (onnxruntime and its session for an ``.onnx``; nothing more for an ``.npz``)
bus            zenoh, one peer session opened on loopback (no scouting)
link           the MAVLink backend's modules (MAVSDK's library, or pymavlink)
=============  ====================================================================

``swarmsearch bench agent`` runs it beside the real agent process (whose peak RSS, USS and PSS
it also samples) and reports both. Loading order matters for the deltas (a part already loaded
by an earlier stage is not counted again), so the order is the agent's own.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from typing import Any

MB = float(2**20)
STAGES = ("interpreter", "numpy", "tracker", "agent code", "policy", "bus", "link")


def _stage_memory(stages: list[dict[str, Any]], name: str) -> None:
    import psutil

    info = psutil.Process().memory_full_info()
    rss_mb, uss_mb = info.rss / MB, info.uss / MB
    before = stages[-1] if stages else {"rss_mb": 0.0, "uss_mb": 0.0}
    stages.append({"stage": name, "rss_mb": round(rss_mb, 1), "uss_mb": round(uss_mb, 1),
                   "rss_added_mb": round(rss_mb - before["rss_mb"], 1),
                   "uss_added_mb": round(uss_mb - before["uss_mb"], 1), "modules": len(sys.modules)})


def measure(policy: str | None, backend: str, scenario_name: str = "paper") -> dict[str, Any]:
    """Load the agent's parts stage by stage (module docstring) in this process; returns
    ``{"stages": [...], "onnxruntime_imported": bool, "onnx_imported": bool, "torch_imported": bool}``."""
    stages: list[dict[str, Any]] = []
    _stage_memory(stages, "interpreter")
    import numpy as np

    _stage_memory(stages, "numpy")
    import sitl_bridge.tracking.filters  # filterpy, scipy.linalg (lean_imports)
    import sitl_bridge.tracking.tracker  # scipy.optimize's assignment, scipy.special

    _stage_memory(stages, "tracker")
    import sitl_bridge.agent.runner
    import sitl_bridge.commands.agent
    from sim.geo import world_to_ned_m
    from sim.scenario import load_scenario
    from sitl_bridge.agent.advised_policy import load_agent_policy
    from sitl_bridge.agent.decision import DecisionInputs, DecisionMaker

    _stage_memory(stages, "agent code")
    scenario = load_scenario(scenario_name)
    # one decision through the agent's own path: the policy with its advisor (and that advisor's
    # team picture) and whatever its contract appends to the observation
    maker = DecisionMaker(scenario, load_agent_policy(policy, scenario, 0), 0)
    start = world_to_ned_m(np.asarray(scenario.uav.starts[0], float), scenario.space.meters_per_unit)
    decision = maker.decide(DecisionInputs(pos_ned_m=start, vel_ned_m_s=np.zeros(3), obstacles=[], peers=[],
                                           visits=np.zeros(scenario.space.grid_shape, np.int64),
                                           found_targets=0, step=0))
    if decision.refusal is not None:
        raise RuntimeError(f"the policy's first decision was refused: {decision.refusal}")
    _stage_memory(stages, "policy")
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    _stage_memory(stages, "bus")
    if backend == "mavsdk":
        import sitl_bridge.links.mavsdk_link
    else:
        import sitl_bridge.links.pymavlink_link  # noqa: F401
    _stage_memory(stages, "link")
    session.close()
    return {"stages": stages, "onnxruntime_imported": "onnxruntime" in sys.modules,
            "onnx_imported": "onnx" in sys.modules, "torch_imported": "torch" in sys.modules}


def measure_in_subprocess(policy: str | None, backend: str, scenario_name: str = "paper",
                          timeout_s: float = 300.0) -> dict[str, Any]:
    """:func:`measure` in a fresh interpreter (this one has loaded other things already)."""
    argv = [sys.executable, "-m", __name__, "--backend", backend, "--scenario", scenario_name]
    if policy is not None:
        argv += ["--policy", policy]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s, check=False)
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"agent memory breakdown failed (exit {done.returncode}): {tail[0]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=None, help="policy name or path (default: the scenario's name)")
    parser.add_argument("--backend", choices=("mavsdk", "pymavlink"), default="mavsdk")
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args(argv)
    print(json.dumps(measure(args.policy, args.backend, args.scenario)))  # noqa: T201
    return 0


if __name__ == "__main__":
    sys.exit(main())
