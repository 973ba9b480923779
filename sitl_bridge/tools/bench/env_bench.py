"""``swarmsearch bench env``: step throughput of the batched search environment.

What is timed is what training pays: ``SearchEnv.step`` with random valid actions, including
the world step, the reward, the episode metrics, auto-reset of ended worlds and building the
next observations. Actions are drawn before timing from a pool that is cycled.

Per number of worlds E: warm up, then ``repeats`` timed repeats; each repeat runs a whole
number of ``max_steps`` episode lengths (at least one), so the auto-resets of every world
fall into each repeat in proportion. Reported per E: the median over repeats of UAV-steps per
second (E * n_uav * steps / seconds) and of the time of one batched step, in wall-clock time;
the same from this process's CPU time (``cpu_*`` keys) tells what a step costs when other
processes share the cores. The single-env figure is the median wall-clock step time with E = 1.

Backends (:mod:`sim.compiled`): every E is timed with ``--backend`` (default ``auto``: the numba
kernels when numba imports, up to ``AUTO_MAX_ENVS`` worlds); ``backends`` names the one each E
ran, ``backend`` the single env's. The single env is also timed on the numpy reference
(``single_env_step_us_numpy``, ``single_env_cpu_step_us_numpy``) when another backend ran it, and
``first_step_s`` is the wall time from building that env to its first step's end (numba
compiling the kernels, or loading them from its disk cache).

BLAS threads matter little (the env does no large matrix products) but are reported; pin
them with ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1`` for one-core figures.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import statistics
import time
from typing import Any

HELP = "step throughput of the batched search env (UAV-steps/s, single-env step time)"
DESCRIPTION = """Time SearchEnv.step (random valid actions, auto-reset and observations included).

examples:
  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 swarmsearch bench env --json
  swarmsearch bench env --scenario large --n-envs 1,256 --seconds 5
  swarmsearch bench env --backend numpy --n-envs 1"""

_ACTION_POOL = 64


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper", help="shipped scenario name or TOML path (default paper)")
    parser.add_argument("--n-envs", default="1,64,1024", type=_env_counts,
                        help="comma-separated numbers of worlds to time (default 1,64,1024)")
    parser.add_argument("--seconds", type=float, default=3.0,
                        help="timed seconds per number of worlds, split over the repeats (default 3)")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats; the median is reported (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="env and action seed (default 0)")
    parser.add_argument("--backend", default="auto", choices=("auto", "numpy", "compiled"),
                        help="SearchEnv backend (default auto: compiled when numba imports, see sim/compiled)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _env_counts(text: str) -> list[int]:
    try:
        counts = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--n-envs must be comma-separated integers, got {text!r}") from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"--n-envs needs integers >= 1, got {text!r}")
    return counts


def run(args: argparse.Namespace) -> int:
    if args.seconds <= 0 or args.repeats < 1:
        raise ValueError("--seconds must be > 0 and --repeats >= 1")
    result = bench_env(args.scenario, args.n_envs, args.seconds, args.repeats, args.seed, args.backend)
    if args.json:
        print(json.dumps(result))  # noqa: T201
    else:
        print(format_table(result))  # noqa: T201
    return 0


def bench_env(scenario_name: str, n_envs_list: list[int], seconds: float, repeats: int = 5,
              seed: int = 0, backend: str = "auto") -> dict[str, Any]:
    """Measure and return the JSON-ready result (keys in the module docstring)."""
    from sim.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    counts = list(dict.fromkeys(n_envs_list))
    if 1 not in counts:
        counts = [1, *counts]
    per_count = {E: time_env(scenario, E, seconds, repeats, seed, backend) for E in counts}
    single = per_count[1]
    numpy_single = single if single["backend"] == "numpy" else time_env(scenario, 1, seconds, repeats, seed, "numpy")
    return {
        "benchmark": "env",
        "scenario": scenario.name,
        "n_uav": scenario.n_uav,
        "action_set": scenario.uav.action_set,
        "uav_steps_per_s": {str(E): per_count[E]["uav_steps_per_s"] for E in counts if E in n_envs_list},
        "step_us": {str(E): per_count[E]["step_us"] for E in counts if E in n_envs_list},
        "single_env_step_us": single["step_us"],
        "backend": single["backend"],
        "backends": {str(E): per_count[E]["backend"] for E in counts if E in n_envs_list},
        "single_env_step_us_numpy": numpy_single["step_us"],
        "first_step_s": single["first_step_s"],
        "repeats": repeats,
        "seconds_per_count": seconds,
        "cpu_uav_steps_per_s": {str(E): per_count[E]["cpu_uav_steps_per_s"] for E in counts if E in n_envs_list},
        "cpu_step_us": {str(E): per_count[E]["cpu_step_us"] for E in counts if E in n_envs_list},
        "single_env_cpu_step_us": single["cpu_step_us"],
        "single_env_cpu_step_us_numpy": numpy_single["cpu_step_us"],
        "steps_timed": {str(E): per_count[E]["steps"] for E in counts},
        "machine": machine_info(),
    }


def time_env(scenario: Any, n_envs: int, seconds: float, repeats: int, seed: int, backend: str) -> dict[str, Any]:
    """One number of worlds timed (the module docstring): ``step_us``, ``uav_steps_per_s``, their
    ``cpu_`` twins, ``steps`` timed, the ``backend`` that ran and ``first_step_s``."""
    import numpy as np

    from sim.env import SearchEnv

    start = time.perf_counter()
    env = SearchEnv(scenario, n_envs=n_envs, seed=seed, backend=backend)
    env.reset()
    pool = _action_pool(env, np.random.default_rng(seed + 1))
    env.step(pool[0])
    first_step_s = time.perf_counter() - start
    episode = scenario.episode.max_steps
    warm_s, _ = _run_steps(env, pool, episode)  # one episode length of warm-up (resets included)
    per_repeat_s = seconds / repeats
    episodes_per_repeat = max(1, round(per_repeat_s / max(warm_s, 1e-9)))
    steps = episodes_per_repeat * episode
    times = [_run_steps(env, pool, steps) for _ in range(repeats)]
    step_s = statistics.median(wall for wall, _ in times) / steps
    cpu_s = statistics.median(cpu for _, cpu in times) / steps
    uav = n_envs * env.n_uav
    return {"step_us": step_s * 1e6, "uav_steps_per_s": uav / step_s, "cpu_step_us": cpu_s * 1e6,
            "cpu_uav_steps_per_s": uav / max(cpu_s, 1e-12), "steps": steps, "backend": env.backend,
            "first_step_s": first_step_s}


def _action_pool(env: Any, rng: Any) -> list[Any]:
    """Random valid actions for the env's action set, drawn before timing."""
    shape = (env.n_envs, env.n_uav)
    if env.action_set.is_discrete:
        return [rng.integers(0, env.action_set.n, size=shape) for _ in range(_ACTION_POOL)]
    speed = env.scenario.uav.speed
    return [rng.uniform(-speed, speed, size=(*shape, 3)) for _ in range(_ACTION_POOL)]


def _run_steps(env: Any, pool: list[Any], steps: int) -> tuple[float, float]:
    """(wall-clock, process CPU) seconds of ``steps`` steps."""
    step = env.step
    n = len(pool)
    start, start_cpu = time.perf_counter(), time.process_time()
    for i in range(steps):
        step(pool[i % n])
    return time.perf_counter() - start, time.process_time() - start_cpu


def machine_info() -> dict[str, Any]:
    """CPU model, cores, numpy version and BLAS threads of this process."""
    import numpy as np

    usable: int | None
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count()
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "numpy": np.__version__,
        "blas_threads": blas_threads(),
        "python": platform.python_version(),
        "env_threads": {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
                        if k in os.environ},
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_threads() -> int | None:
    """Threads numpy's BLAS uses: threadpoolctl when installed, else the bundled OpenBLAS
    queried directly, else None."""
    try:
        from threadpoolctl import threadpool_info

        counts = [int(p["num_threads"]) for p in threadpool_info() if p.get("user_api") == "blas"]
        if counts:
            return max(counts)
    except ImportError:
        pass
    import ctypes

    import numpy as np

    for lib in glob.glob(os.path.join(os.path.dirname(np.__path__[0]), "numpy.libs", "*openblas*")):
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads"):
            func = getattr(handle, name, None)
            if func is not None:
                return int(func())
    return None


def format_table(result: dict[str, Any]) -> str:
    """A short human-readable table of a :func:`bench_env` result."""
    m = result["machine"]
    lines = [f"scenario {result['scenario']} ({result['n_uav']} UAVs, {result['action_set']}); "
             f"{m['cpu_model']}, {m['usable_cores']} usable cores, numpy {m['numpy']}, "
             f"BLAS threads {m['blas_threads']}",
             f"{'n_envs':>8s} {'backend':>9s} {'step_us':>12s} {'uav_steps_per_s':>16s} {'cpu_step_us':>12s} "
             f"{'per_cpu_s':>12s}"]
    for key, rate in result["uav_steps_per_s"].items():
        lines.append(f"{key:>8s} {result['backends'][key]:>9s} {result['step_us'][key]:12.1f} {rate:16,.0f} "
                     f"{result['cpu_step_us'][key]:12.1f} {result['cpu_uav_steps_per_s'][key]:12,.0f}")
    lines.append(f"single env: {result['single_env_step_us']:.1f} us/step on {result['backend']} "
                 f"(numpy {result['single_env_step_us_numpy']:.1f}; median of {result['repeats']}); "
                 f"first step {result['first_step_s']:.2f} s after building the env")
    return "\n".join(lines)
