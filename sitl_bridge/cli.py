"""The ``swarmsearch`` command line.

Each subcommand lives in its own module under :mod:`sitl_bridge.commands` and exposes
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``. Command modules
import their heavy dependencies (torch, zenoh, mavsdk) inside ``run`` so that ``--help``
and the agent path stay light.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

#: subcommand name -> module path. Order is the order ``--help`` lists them in.
COMMAND_MODULES: dict[str, str] = {
    "scenario": "sitl_bridge.commands.scenario",
    "eval": "sitl_bridge.commands.evaluate",
    "bench": "sitl_bridge.commands.bench",
    "sitl": "sitl_bridge.commands.sitl",
    "keygen": "sitl_bridge.commands.keygen",
    "train": "sitl_bridge.commands.train",
    "plot": "sitl_bridge.commands.plot",
    "export": "sitl_bridge.commands.export",
    "agent": "sitl_bridge.commands.agent",
    "swarm": "sitl_bridge.commands.swarm",
    "view": "sitl_bridge.commands.view",
    "web": "sitl_bridge.commands.web",
    "replay": "sitl_bridge.commands.replay",
    "router": "sitl_bridge.commands.router",
    "fuzz": "sitl_bridge.commands.fuzz",
    "relay": "sitl_bridge.commands.relay",
}

#: Commands that run deployed, many to a machine (one per UAV, the server): they pin their own
#: BLAS/OpenMP pools to one thread before the parser's imports load numpy (issue 15).
SINGLE_THREADED_COMMANDS = frozenset({"agent", "sitl"})

log = logging.getLogger("swarmsearch")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per available command module."""
    parser = argparse.ArgumentParser(
        prog="swarmsearch",
        description="Multi-UAV cooperative target search: scenarios, training, evaluation, "
        "simulated autopilots over MAVLink and per-UAV agents over zenoh.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-v info, -vv debug)")
    add_module_subcommands(parser, COMMAND_MODULES, dest="command", metavar="COMMAND", default_key="_module")
    return parser


def add_module_subcommands(parser: argparse.ArgumentParser, modules: dict[str, str], *, dest: str,
                           metavar: str, default_key: str) -> None:
    """One required subcommand per module path: each module gives ``HELP``, optional
    ``DESCRIPTION`` and ``add_arguments(parser)``; the chosen module lands in ``default_key``."""
    sub = parser.add_subparsers(dest=dest, metavar=metavar)
    sub.required = True
    for name, module_path in modules.items():
        module = importlib.import_module(module_path)
        cmd = sub.add_parser(name, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP),
                             formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(cmd)
        cmd.set_defaults(**{default_key: module})


def configure_logging(verbosity: int) -> None:
    """Log to stderr; warnings by default, more with -v."""
    level = logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``swarmsearch`` console script."""
    words = [w for w in (sys.argv[1:] if argv is None else argv) if not w.startswith("-")]
    if words and words[0] in SINGLE_THREADED_COMMANDS:
        from sitl_bridge.agent.thread_pools import pin_single_thread

        pin_single_thread()
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose)
    try:
        return int(args._module.run(args) or 0)
    except KeyboardInterrupt:
        log.warning("interrupted")
        return 130
    except (ValueError, OSError) as exc:
        # Bad input (scenario, artifact, config, file) ends with one clear line, not a traceback.
        log.debug("command failed", exc_info=True)
        print(f"swarmsearch {args.command}: error: {exc}", file=sys.stderr)  # noqa: T201
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
