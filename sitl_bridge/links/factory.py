"""Open an autopilot link by backend name: ``open_link("mavsdk", "udpin://0.0.0.0:14540")``.

:func:`make_link` and the backends take a parsed :class:`~sitl_bridge.mavlink.urls.LinkUrl`
(the agent parses ``--connect`` once, into its configuration); :func:`open_link`, the
outermost entry, also takes the URL as text and parses it here.
"""

from __future__ import annotations

import os
import time

from sitl_bridge.links.base import AutopilotLink, Clock, LinkConfigError
from sitl_bridge.mavlink.signing import SigningKeyError, read_key_file
from sitl_bridge.mavlink.signing_session import default_state_path
from sitl_bridge.mavlink.urls import LinkUrl, LinkUrlError, parse_link_url

BACKENDS = ("mavsdk", "pymavlink")
DEFAULT_BACKEND = "mavsdk"


def make_link(backend: str, url: LinkUrl, *, system_id: int | None = None,
              signing_key_file: str | os.PathLike[str] | None = None, accept_unsigned: bool = False,
              clock: Clock = time.monotonic, signing_state_file: str | os.PathLike[str] | None = None) -> AutopilotLink:
    """A link to ``url`` that is not connected yet; all configuration errors are raised here,
    as :class:`LinkConfigError` naming the backend or key file.

    ``signing_key_file`` (a :mod:`~sitl_bridge.mavlink.signing` key file) makes every outgoing
    frame signed; only the pymavlink backend can do that. ``accept_unsigned`` lets a signing
    link accept unsigned frames from the vehicle (for autopilots that verify but do not sign).
    The signing timestamp persists in ``signing_state_file`` (default: next to the key file,
    named after the URL, so agents sharing a key keep separate states).
    """
    if backend not in BACKENDS:
        raise LinkConfigError(f"unknown autopilot link backend {backend!r} (choose from {', '.join(BACKENDS)})")
    if not isinstance(url, LinkUrl):
        raise TypeError(f"make_link takes a parsed LinkUrl (parse_link_url), got {type(url).__name__} {url!r}")
    if backend == "mavsdk":
        if signing_key_file is not None:
            raise LinkConfigError(
                "MAVLink 2 signing was requested, but the mavsdk backend cannot sign: MAVSDK sends every "
                "message unsigned and does not check signatures. Use --backend pymavlink for a signed link.")
        from sitl_bridge.links.mavsdk_link import MavsdkLink

        return MavsdkLink(url, system_id=system_id, clock=clock)
    key, state = None, None
    if signing_key_file is not None:
        try:
            key = read_key_file(signing_key_file)
        except SigningKeyError as exc:
            raise LinkConfigError(str(exc)) from None
        state = signing_state_file or default_state_path(signing_key_file, f"link-{url}")
    from sitl_bridge.links.pymavlink_link import PymavlinkLink

    return PymavlinkLink(url, system_id=system_id, signing_key=key, accept_unsigned=accept_unsigned, clock=clock,
                         signing_state_path=None if state is None else str(state))


def open_link(backend: str, url: LinkUrl | str, *, connect_timeout_s: float = 30.0, system_id: int | None = None,
              signing_key_file: str | os.PathLike[str] | None = None, accept_unsigned: bool = False,
              clock: Clock = time.monotonic) -> AutopilotLink:
    """:func:`make_link`, then ``connect(connect_timeout_s)``; the link is closed if that fails.

    ``url`` may be text here (parsed by :func:`~sitl_bridge.mavlink.urls.parse_link_url`; a
    bad one raises :class:`LinkConfigError` naming it).
    """
    if not isinstance(url, LinkUrl):
        try:
            url = parse_link_url(url)
        except LinkUrlError as exc:
            raise LinkConfigError(str(exc)) from None
    link = make_link(backend, url, system_id=system_id, signing_key_file=signing_key_file,
                     accept_unsigned=accept_unsigned, clock=clock)
    try:
        link.connect(connect_timeout_s)
    except BaseException:
        link.close()
        raise
    return link
