"""``swarmsearch keygen --out FILE``: a new MAVLink 2 signing key, stored owner-only (0600)."""

from __future__ import annotations

import argparse
import logging

HELP = "generate a MAVLink 2 signing key file (32 random bytes, owner-only permissions)"
DESCRIPTION = """Generate a MAVLink 2 signing key: 32 bytes from the operating system's random
source, written as one line of 64 hex characters with mode 0600.

Give the same file to the simulated autopilots (swarmsearch sitl --signing-key FILE) and to
each agent using the pymavlink backend (swarmsearch agent --backend pymavlink --signing-key FILE).
The mavsdk backend cannot sign.

examples:
  swarmsearch keygen --out ~/.config/swarmsearch/mavlink.key
  swarmsearch keygen --out mavlink.key --force      # replace an existing key"""

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="FILE", help="where to write the key file")
    parser.add_argument("--force", action="store_true", help="replace FILE if it exists")


def run(args: argparse.Namespace) -> int:
    from sitl_bridge.mavlink.signing import generate_key, write_key_file

    path = write_key_file(args.out, generate_key(), overwrite=args.force)
    log.info("wrote signing key %s", path)
    print(f"wrote MAVLink 2 signing key to {path} (mode 0600)")  # noqa: T201
    return 0
