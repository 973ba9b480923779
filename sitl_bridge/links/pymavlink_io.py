"""The pymavlink connection under :class:`~sitl_bridge.links.pymavlink_link.PymavlinkLink`:
open it with MAVLink 2 forced, sign if asked, read it on a thread, send under a lock.

pymavlink traps handled here (see ``shared/MAVLINK.md``):

- ``mavutil`` picks MAVLink 1 or 2 from ``MAVLINK20`` when it is imported, and only upgrades
  after receiving a MAVLink 2 frame. :func:`load_mavutil` sets ``MAVLINK20=1`` before the
  import, and re-selects the v20 dialect if ``mavutil`` was imported earlier without it.
- Over UDP each datagram holds whole frames; ``mavutil``'s parser buffer spans datagrams,
  so one truncated frame could swallow good frames that follow. :class:`MavlinkIO` parses
  each UDP datagram on its own and drops what is left of it.

Malformed input never stops the reader: it is dropped and counted in :attr:`MavlinkIO.rejects`
(``bad_data``, ``truncated``, ``unknown_msgid``, ``handler_error``; with signing also ``unsigned``,
``bad_signature``, ``replay`` and ``stale_timestamp``).

Signing goes through pymavlink's ``setup_signing`` and a
:class:`~sitl_bridge.mavlink.signing_session.SigningSession`, which keeps the outgoing timestamp
at least the wall clock and persists it in ``signing_state_path`` (if given) before use, so a
restarted agent never reuses a timestamp and refuses frames replayed from before the restart.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

from sitl_bridge.links.base import LinkConfigError, LinkError
from sitl_bridge.mavlink.signing_session import SigningSession, SigningStateError, TimestampStore
from sitl_bridge.mavlink.urls import LinkUrl

log = logging.getLogger(__name__)

#: Our identity on the link, as a ground station (MAVSDK's GROUND_STATION default).
GCS_SYSTEM_ID = 245
GCS_COMPONENT_ID = 190
#: Messages a signing autopilot may send unsigned (ArduPilot and PX4 allow radio status).
UNSIGNED_ALLOWED_MSGIDS = frozenset({109, 166})  # RADIO_STATUS, RADIO
#: udpin: forget a peer after this long without a packet from it (MAVSDK uses 10 s).
UDP_PEER_TIMEOUT_S = 10

#: A datagram is re-scanned after at most this many frames that run past its end.
MAX_RESCANS_PER_DATAGRAM = 64

MessageHandler = Callable[[Any], None]


def load_mavutil() -> Any:
    """``pymavlink.mavutil`` with the MAVLink 2 ``ardupilotmega`` dialect selected."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        mavutil.set_dialect(mavutil.current_dialect)
    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pragma: no cover - pymavlink without v20
        raise LinkError("pymavlink link: pymavlink did not select a MAVLink 2 dialect")
    return mavutil


class MavlinkIO:
    """One ``mavutil`` connection with a reader thread that hands each message to ``handler``."""

    def __init__(self, url: LinkUrl, handler: MessageHandler, *, signing_key: bytes | None = None,
                 accept_unsigned: bool = False, signing_link_id: int | None = None,
                 signing_state_path: str | os.PathLike[str] | None = None) -> None:
        self.url = url
        self.rejects: Counter[str] = Counter()
        self.received = 0
        self.received_types: Counter[str] = Counter()  # accepted messages by type
        self._handler = handler
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._mavutil = load_mavutil()
        self.mavlink = self._mavutil.mavlink
        self.session: SigningSession | None = None
        if signing_key is not None:
            try:
                store = TimestampStore(signing_state_path)
            except SigningStateError as exc:
                raise LinkConfigError(str(exc)) from None
            self.session = SigningSession(signing_key, store, link_id=signing_link_id, accept_unsigned=accept_unsigned,
                                          allow_unsigned_msgids=UNSIGNED_ALLOWED_MSGIDS, refusals=self.rejects)
        self.conn = self._open()
        self.signing = signing_key is not None
        if self.session is not None:
            self._setup_signing(self.session, signing_link_id)
        self._thread = threading.Thread(target=self._read_loop, name=f"pymavlink-reader-{url}", daemon=True)

    def _open(self) -> Any:
        url = self.url
        kwargs: dict[str, Any] = {"source_system": GCS_SYSTEM_ID, "source_component": GCS_COMPONENT_ID}
        if url.is_serial:
            kwargs["baud"] = url.baud
        if url.scheme == "udpin":
            kwargs["udp_timeout"] = UDP_PEER_TIMEOUT_S
        if url.scheme == "tcpout":
            kwargs.update(autoreconnect=True, retries=1)
        try:
            conn = self._mavutil.mavlink_connection(url.pymavlink_device(), **kwargs)
        except ModuleNotFoundError as exc:
            raise LinkConfigError(f"pymavlink link: {url} needs the Python package {exc.name!r} "
                                  "(serial links: pip install pyserial)") from None
        except OSError as exc:
            raise LinkError(f"pymavlink link: cannot open {url}: {exc.strerror or exc}") from None
        if url.scheme == "serial_flowcontrol":
            conn.set_rtscts(True)
        conn.mav.robust_parsing = True
        return conn

    def _setup_signing(self, session: SigningSession, link_id: int | None) -> None:
        """pymavlink's ``setup_signing`` (link id: ours, or mavutil's next one), then the
        session takes over the allow list, the timestamp floor and the refusal counts."""
        self.conn.setup_signing(session.key, sign_outgoing=True, initial_timestamp=session.initial_timestamp(),
                                link_id=link_id)
        try:
            session.attach(self.conn.mav)
        except SigningStateError as exc:
            self.conn.close()
            raise LinkConfigError(str(exc)) from None

    def start(self) -> None:
        self._thread.start()

    def send(self, build: Callable[[Any], Any]) -> None:
        """Send ``build(mav)``'s message; e.g. ``io.send(lambda m: m.heartbeat_encode(...))``."""
        with self._send_lock:
            if self._stop.is_set():
                return
            if self.session is None:
                self.conn.mav.send(build(self.conn.mav))
                return
            with self.session.lock:
                self.session.before_send()
                self.conn.mav.send(build(self.conn.mav))

    # --- reading ----------------------------------------------------------------------
    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                fd = self.conn.fd
                if fd is None:
                    self._stop.wait(0.1)
                    continue
                readable, _, _ = select.select([fd], [], [], 0.1)
                if not readable:
                    continue
                for msg in self._read_ready():
                    self._dispatch(msg)
            except (OSError, ValueError) as exc:
                if self._stop.is_set():
                    return
                self.rejects["io_error"] += 1
                log.debug("pymavlink link: read error on %s: %s", self.url, exc)
                self._stop.wait(0.1)

    def _read_ready(self) -> list[Any]:
        if self.url.is_udp:
            return self._parse_datagram(bytes(self.conn.recv()))
        messages = []
        for _ in range(256):  # stream link: drain what is buffered, then select again
            msg = self.conn.recv_msg()
            if msg is None:
                break
            messages.append(msg)
        return messages

    def _parse_datagram(self, data: bytes) -> list[Any]:
        """All frames of one UDP datagram.

        A frame that runs past the end of the datagram (truncated, or lying about its length)
        is counted and scanning resumes at the next frame marker after its start, so good
        frames behind it are still found; nothing is carried over to the next datagram.
        """
        mav = self.conn.mav
        messages: list[Any] = []
        start = 0
        for _ in range(MAX_RESCANS_PER_DATAGRAM):
            if start >= len(data):
                break
            self._reset_parser()
            messages.extend(mav.parse_buffer(data[start:]) or [])
            if mav.buf_len() == 0:
                break
            self.rejects["truncated"] += 1
            stuck_at = start + mav.buf_index
            markers = [i for i in (data.find(b"\xfd", stuck_at + 1), data.find(b"\xfe", stuck_at + 1)) if i >= 0]
            if not markers:
                break
            start = min(markers)
        self._reset_parser()
        return messages

    def _reset_parser(self) -> None:
        mav = self.conn.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = self.mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def _dispatch(self, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" not in reason.lower():
                self.rejects["bad_data"] += 1
            elif self.session is None:
                self.rejects["bad_signature"] += 1
            # else: the signing session counted it by reason (unsigned, bad_signature, replay, ...)
            return
        if msg.get_type().startswith("UNKNOWN_"):  # pymavlink's MAVLink_unknown: a msgid not in the dialect
            self.rejects["unknown_msgid"] += 1
            return
        self.received += 1
        self.received_types[msg.get_type()] += 1
        try:
            self._handler(msg)
        except Exception:
            self.rejects["handler_error"] += 1
            log.exception("pymavlink link: handling %s failed", msg.get_type())

    def close(self) -> None:
        """Stop the reader and close the connection. Idempotent."""
        if self._stop.is_set():
            return
        with self._send_lock:
            self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self.conn.close()
