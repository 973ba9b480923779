"""The ``access_control`` block of the shipped ``acl-peer.json5``, written from the topic table.

:func:`render_access_control` turns :func:`sitl_bridge.bus.security.access_control` (rules
derived from :data:`sitl_bridge.bus.topics.TOPICS`) into the commented JSON5 block the
shipped example holds; the test suite checks that the file's block is exactly that text.
After a change to the topic table, rewrite the file's block with::

    python -m sitl_bridge.bus.acl_example          # rewrites sitl_bridge/configs/acl-peer.json5
    python -m sitl_bridge.bus.acl_example --check  # exit status 1 if the file is out of date

Everything outside the block (TLS paths, endpoints, the header comment) stays hand-written.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from sitl_bridge.bus.security import FEED_NAME, access_control, shipped_config, uav_name

log = logging.getLogger(__name__)

EXAMPLE_NAME = "acl-peer.json5"
#: The team size of the shipped example (the paper's four UAVs).
EXAMPLE_N_UAV = 4
BLOCK_START = "  access_control: {\n"
BLOCK_END = "\n  },\n"
LINE_LENGTH = 120
INDENT = "      "
#: A comment written above the rule of this id.
RULE_COMMENTS = {
    "swarm-reads": "subscribing (also to liveliness, with history) is a read: every member, both ways",
    "own-publications-out": "what this party itself sends out to the members",
    "feed-publishes": "the simulator's feed: radar scans for any UAV and the world truth",
    f"{uav_name(0)}-publishes": "each agent: only its own keys",
}


def _value(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return json.dumps(value)


def _entry(obj: dict[str, Any]) -> list[str]:
    """``{ key: value, ... },`` filled greedily into lines of at most LINE_LENGTH characters,
    breaking only between keys."""
    pieces = [f"{key}: {_value(value)}," for key, value in obj.items()]
    pieces[-1] = pieces[-1][:-1] + " },"
    lines = [INDENT + "{ " + pieces[0]]
    for piece in pieces[1:]:
        if len(lines[-1]) + 1 + len(piece) <= LINE_LENGTH:
            lines[-1] += " " + piece
        else:
            lines.append(INDENT + "  " + piece)
    return lines


def render_access_control(n_uav: int = EXAMPLE_N_UAV, feed_name: str = FEED_NAME) -> str:
    """The ``access_control: {...},`` block (two-space indented, as in the shipped file)."""
    acl = access_control(n_uav, feed_name)
    lines = [BLOCK_START.rstrip("\n"), f"    enabled: {json.dumps(acl['enabled'])},",
             f"    default_permission: {json.dumps(acl['default_permission'])},"]
    for section in ("rules", "subjects", "policies"):
        lines.append(f"    {section}: [")
        for entry in acl[section]:
            comment = RULE_COMMENTS.get(entry["id"]) if section == "rules" else None
            if comment:
                lines.append(f"{INDENT}// {comment}")
            lines.extend(_entry(entry))
        lines.append("    ],")
    return "\n".join(lines) + BLOCK_END


def _split(text: str, path: Path) -> tuple[str, str, str]:
    start = text.find(BLOCK_START)
    end = text.find(BLOCK_END, start)
    if start < 0 or end < 0:
        raise ValueError(f"{path}: no {BLOCK_START.strip()!r} ... '}},' block at two-space indent")
    end += len(BLOCK_END)
    return text[:start], text[start:end], text[end:]


def shipped_block(path: Path | None = None) -> str:
    """The ``access_control`` block of the shipped example as it is on disk."""
    path = path or shipped_config(EXAMPLE_NAME)
    return _split(path.read_text(encoding="utf-8"), path)[1]


def update_shipped_example(path: Path | None = None) -> bool:
    """Rewrite the example's block from the topic table; returns whether the file changed."""
    path = path or shipped_config(EXAMPLE_NAME)
    head, block, tail = _split(path.read_text(encoding="utf-8"), path)
    rendered = render_access_control()
    if block == rendered:
        return False
    path.write_text(head + rendered + tail, encoding="utf-8")
    return True


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl_bridge.bus.acl_example [--check]``."""
    parser = argparse.ArgumentParser(prog="python -m sitl_bridge.bus.acl_example", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only report whether the file is up to date")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    path = shipped_config(EXAMPLE_NAME)
    if args.check:
        stale = shipped_block(path) != render_access_control()
        log.info("%s: %s", path, "out of date with the topic table" if stale else "up to date")
        return 1 if stale else 0
    log.info("%s: %s", path, "rewritten from the topic table" if update_shipped_example(path) else "already up to date")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
