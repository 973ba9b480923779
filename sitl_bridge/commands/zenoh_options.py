"""The zenoh options of ``swarmsearch sitl``, ``agent``, ``view`` and ``router``, declared once.

:func:`add_zenoh_arguments` adds, with one spelling for every command:

- ``--zenoh-config FILE``: a zenoh JSON5 configuration (endpoints, routers, TLS, ACL);
- ``--zenoh-connect ENDPOINT`` / ``--zenoh-listen ENDPOINT`` (repeatable): written over it;
- ``--no-multicast-scouting`` (peers: scouting is zenoh's default) or, for the router, whose
  default is off, ``--multicast-scouting``.

Older spellings still parse but are hidden from ``--help``: ``--no-multicast`` (agent, view)
and the router's ``--config``, ``--connect`` and ``--listen``.
:func:`zenoh_config_from_args` turns the parsed options into a ``zenoh.Config``
(:func:`sitl_bridge.bus.config.zenoh_config`; a bad file or endpoint raises ``BusError``).
"""

from __future__ import annotations

import argparse
from typing import Any


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, router: bool = False) -> None:
    """Add the zenoh options to ``parser`` (see the module docstring).

    router: the options of a zenoh router (multicast scouting off unless asked for, and
    the router's old ``--config/--connect/--listen`` accepted as hidden aliases).
    """
    group = parser.add_argument_group("zenoh")
    group.add_argument("--zenoh-config", dest="zenoh_config", default=None, metavar="FILE",
                       help="zenoh JSON5 configuration file (endpoints, routers, TLS, access control)")
    group.add_argument("--zenoh-connect", dest="zenoh_connect", action="append", default=[], metavar="ENDPOINT",
                       help="zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable)")
    group.add_argument("--zenoh-listen", dest="zenoh_listen", action="append", default=[], metavar="ENDPOINT",
                       help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    if router:
        group.add_argument("--multicast-scouting", dest="zenoh_multicast_scouting", action="store_const",
                           const=True, default=False,
                           help="answer zenoh multicast scouting (off by default: clients name the router)")
        for old, dest, action in (("--config", "zenoh_config", "store"), ("--connect", "zenoh_connect", "append"),
                                  ("--listen", "zenoh_listen", "append")):
            group.add_argument(old, dest=dest, action=action, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    else:
        group.add_argument("--no-multicast-scouting", dest="zenoh_multicast_scouting", action="store_const",
                           const=False, default=None,
                           help="turn zenoh multicast scouting off (on by default: peers on one network "
                           "find each other)")
        group.add_argument("--no-multicast", dest="zenoh_multicast_scouting", action="store_const", const=False,
                           default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def zenoh_config_from_args(args: argparse.Namespace, lease_s: float | None = None) -> Any:
    """The ``zenoh.Config`` the options in ``args`` ask for (``lease_s``: the transport lease, s).

    Raises :class:`~sitl_bridge.bus.config.BusError` naming a bad file or endpoint.
    """
    from sitl_bridge.bus.config import zenoh_config

    return zenoh_config(args.zenoh_config, listen=args.zenoh_listen, connect=args.zenoh_connect,
                        multicast_scouting=args.zenoh_multicast_scouting, lease_s=lease_s)


def describe_zenoh_args(args: argparse.Namespace) -> str:
    """The zenoh options in ``args`` in words, for error messages."""
    return (f"zenoh config file {args.zenoh_config!r}, listen {list(args.zenoh_listen)}, "
            f"connect {list(args.zenoh_connect)}")
