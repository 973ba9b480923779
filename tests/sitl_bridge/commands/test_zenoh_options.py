"""One spelling of the zenoh options in ``sitl``, ``agent``, ``view`` and ``router``
(:mod:`sitl_bridge.commands.zenoh_options`); the old spellings still parse, hidden from --help."""

from __future__ import annotations

import json

import pytest

from sitl_bridge.cli import build_parser
from sitl_bridge.commands.zenoh_options import zenoh_config_from_args

PEERS = {"sitl": [], "agent": ["--uav", "0"], "view": ["--swarm-id", "s"]}


def _help(command: str) -> tuple[str, list[str]]:
    """The command's --help text, and the option strings its usage line lists."""
    parser = build_parser()
    sub = next(a for a in parser._subparsers._group_actions if a.dest == "command")  # type: ignore[union-attr]
    command_parser = sub.choices[command]
    usage = command_parser.format_usage().replace("[", " ").replace("]", " ").split()
    return command_parser.format_help(), [word for word in usage if word.startswith("--")]


@pytest.mark.parametrize("command", sorted(PEERS))
def test_peer_commands_share_one_spelling(command: str) -> None:
    text, usage = _help(command)
    for flag in ("--zenoh-config", "--zenoh-connect", "--zenoh-listen", "--no-multicast-scouting"):
        assert flag in text and flag in usage
    assert "--no-multicast" not in usage  # the old spelling is hidden
    parse = build_parser().parse_args
    assert parse([command, *PEERS[command]]).zenoh_multicast_scouting is None  # zenoh's default: scouting on
    for spelling in ("--no-multicast-scouting", "--no-multicast"):
        args = parse([command, *PEERS[command], spelling, "--zenoh-connect", "tcp/127.0.0.1:7447",
                      "--zenoh-connect", "tcp/127.0.0.1:7448", "--zenoh-listen", "tcp/127.0.0.1:0"])
        assert args.zenoh_multicast_scouting is False
        conf = zenoh_config_from_args(args)
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
        assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]
        assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


def test_the_router_takes_the_same_options_and_its_old_spellings() -> None:
    text, usage = _help("router")
    for flag in ("--zenoh-config", "--zenoh-connect", "--zenoh-listen", "--multicast-scouting"):
        assert flag in text and flag in usage
    assert not {"--listen", "--connect", "--config"} & set(usage)
    parse = build_parser().parse_args
    new = parse(["router", "--zenoh-listen", "tcp/127.0.0.1:7999", "--zenoh-connect", "tcp/10.0.0.2:7447",
                 "--zenoh-config", "r.json5"])
    old = parse(["router", "--listen", "tcp/127.0.0.1:7999", "--connect", "tcp/10.0.0.2:7447", "--config", "r.json5"])
    for args in (new, old):
        assert (args.zenoh_listen, args.zenoh_connect, args.zenoh_config) == (
            ["tcp/127.0.0.1:7999"], ["tcp/10.0.0.2:7447"], "r.json5")
        assert args.zenoh_multicast_scouting is False  # a router answers scouting only when asked
    assert parse(["router", "--multicast-scouting"]).zenoh_multicast_scouting is True
