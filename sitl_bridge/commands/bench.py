"""``swarmsearch bench BENCHMARK``: the performance figures the issues ask for.

Each sub-benchmark is a module (usually under :mod:`sitl_bridge.tools.bench`) exposing ``HELP``,
optional ``DESCRIPTION``, ``add_arguments(parser)`` and ``run(args) -> int``, with its heavy
imports inside ``run``, exactly like a top-level command. Adding one is one line in
:data:`BENCHMARKS`.
"""

from __future__ import annotations

import argparse

HELP = "measure performance figures (env step throughput, ...)"
DESCRIPTION = """Measure the performance figures the project reports.

examples:
  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 swarmsearch bench env --json
  swarmsearch bench env --help"""

#: sub-benchmark name -> module path. Order is the order ``--help`` lists them in.
BENCHMARKS: dict[str, str] = {
    "env": "sitl_bridge.tools.bench.env_bench",
    "sitl": "sitl_bridge.tools.bench.sitl_bench",
    "agent": "sitl_bridge.tools.bench.agent_bench",
    "tracking": "sitl_bridge.tools.bench.tracking_bench",
    "train": "sitl_bridge.tools.bench.train_bench",
    "ray-train": "sitl_bridge.tools.bench.ray_train_bench",
    "swarm": "sitl_bridge.tools.bench.swarm_bench",
    "search": "sitl_bridge.tools.bench.search_bench",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sitl_bridge.cli import add_module_subcommands

    add_module_subcommands(parser, BENCHMARKS, dest="benchmark", metavar="BENCHMARK", default_key="_benchmark")


def run(args: argparse.Namespace) -> int:
    return int(args._benchmark.run(args) or 0)
