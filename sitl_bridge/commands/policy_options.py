"""``--policy-meta``: the policy contract given on the command line, for an ``.onnx`` model exported
by another trainer without this project's metadata (``swarmsearch agent``, ``swarm`` and ``eval``).

Kept free of heavy imports: building the CLI parser imports this module.
"""

from __future__ import annotations

import argparse

from policy.runtime.contract import CONTRACT_FIELDS, REQUIRED_FIELDS

POLICY_META_HELP = (
    "the policy contract of an .onnx model that does not carry swarmsearch metadata (one exported by "
    "another trainer), as KEY=VALUE[,KEY=VALUE...] (repeatable); it takes the place of the model's own keys. "
    f"Required: {', '.join(REQUIRED_FIELDS)}. Fields: "
    + "; ".join(f"{key}: {what}" for key, what in CONTRACT_FIELDS.items())
    + ". E.g. for the paper scenario: --policy-meta layout_version=3,obs_dim=105,action_set=paper5,n_actions=5 "
    "(a missing field's error names what the scenario needs). The model's inputs and outputs are still checked")


def add_policy_meta_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy-meta", action="append", default=[], metavar="KEY=VALUE[,...]",
                        help=POLICY_META_HELP)


def policy_meta_from_args(args: argparse.Namespace) -> dict[str, str]:
    """The contract metadata ``--policy-meta`` gave ({} when none); PolicyContractError (a
    ValueError: one line, exit 2) naming a bad field or value."""
    from policy.runtime.contract import parse_contract_fields

    return parse_contract_fields(getattr(args, "policy_meta", None) or [])
