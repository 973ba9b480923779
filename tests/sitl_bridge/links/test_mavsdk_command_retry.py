"""A MAVSDK command that times out (its acknowledgement lost on a lossy link) is sent again;
other results fail at once. The link is not connected: ``_call`` runs the callable it is given."""

from __future__ import annotations

import pytest
from mavsdk.plugins.action import ActionError, ActionResult

from sitl_bridge.links.base import CommandRejectedError
from sitl_bridge.links.mavsdk_link import COMMAND_ATTEMPTS, MavsdkLink
from sitl_bridge.mavlink.urls import parse_link_url


class _Flaky:
    """Fails with ``result`` for the first ``failures`` calls, then succeeds."""

    def __init__(self, failures: int, result: ActionResult = ActionResult.TIMEOUT) -> None:
        self.failures, self.result, self.calls = failures, result, 0

    def __call__(self) -> str:
        self.calls += 1
        if self.calls <= self.failures:
            raise ActionError(self.result, "takeoff()")
        return "done"


def _link() -> MavsdkLink:
    link = MavsdkLink(parse_link_url("udpin://127.0.0.1:14540"))
    link._mavsdk = object()  # _call only checks that a session exists
    return link


def test_a_timed_out_command_is_sent_again_until_it_goes_through() -> None:
    command = _Flaky(failures=COMMAND_ATTEMPTS - 1)
    assert _link()._call("takeoff", command) == "done"
    assert command.calls == COMMAND_ATTEMPTS


def test_a_command_that_keeps_timing_out_fails_naming_the_attempts() -> None:
    command = _Flaky(failures=COMMAND_ATTEMPTS + 5)
    with pytest.raises(CommandRejectedError, match=f"takeoff failed: TIMEOUT \\({COMMAND_ATTEMPTS} attempts\\)"):
        _link()._call("takeoff", command)
    assert command.calls == COMMAND_ATTEMPTS


def test_a_denied_command_is_not_repeated() -> None:
    command = _Flaky(failures=1, result=ActionResult.COMMAND_DENIED)
    with pytest.raises(CommandRejectedError, match=r"takeoff failed: COMMAND_DENIED$"):
        _link()._call("takeoff", command)
    assert command.calls == 1
