"""MAVLink 2 signing of one party (a simulated vehicle or an agent link), on pymavlink's own
signing code, with replay protection that survives restarts.

pymavlink signs (``MAVLink_message.sign_packet``) and checks (``MAVLink.check_signature``):
signature = first 6 bytes of sha256(key + frame + link_id + 48-bit timestamp), timestamps in
10 microsecond units since 2015-01-01, and each stream (link id, sysid, compid) must move its
timestamp forward; a new stream may start at most one minute behind our own timestamp.
:class:`SigningSession` wraps that check (it does not re-implement the hash) to

- name each refusal: ``unsigned`` (not signed, or MAVLink 1, and not on the allow list),
  ``bad_signature``, ``replay`` (timestamp not after the stream's last one, or not after the
  persisted high-water mark: a frame captured before a restart), ``stale_timestamp`` (a new
  stream more than one minute behind);
- keep a forged frame from moving a stream's timestamp: pymavlink stores a stream's timestamp
  before it compares the signature, so one forged frame with a huge timestamp would lock the
  real sender out; here the stream's previous timestamp is put back when the signature fails;
- keep the own timestamp at least the wall clock (as ArduPilot does on GPS time), so that a
  peer resynchronises from our frames after either side restarts;
- persist a high-water mark (:class:`TimestampStore`) *before* any timestamp above it is sent
  or accepted, reserving :data:`RESERVE_AHEAD_TICKS` more each time (about one write per
  second): after a restart, even after ``kill -9``, every timestamp ever sent or accepted is at
  most the persisted value, the own timestamp resumes above it, and incoming frames at or below
  it are refused as replays.

Unsigned messages allowed while signing (the autopilots' own lists): ArduPilot's
``GCS_Signing.cpp`` accepts RADIO_STATUS (109) and RADIO (166); PX4's
``mavlink_sign_control.cpp`` accepts RADIO_STATUS, ADSB_VEHICLE (246) and COLLISION (247).
Neither accepts HEARTBEAT unsigned, so neither do we: an unsigned ground station is not
"connected" to a signing vehicle.

The state file is JSON, ``{"version": 1, "timestamp": N}``, replaced atomically (temporary
file, fsync, rename) with mode 0600; one that group or others may write is refused (whoever
can lower it can reopen replays).
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import stat
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sitl_bridge.mavlink.signing import KEY_LEN, SigningKeyError

log = logging.getLogger(__name__)

#: Unix time of the MAVLink signing epoch, 2015-01-01T00:00:00Z.
SIGNING_EPOCH_UNIX_S = 1420070400
#: Signing timestamp units per second (10 microseconds each).
TICKS_PER_S = 100_000
#: A new stream may start at most this far behind our timestamp (pymavlink and the C library).
NEW_STREAM_MAX_BEHIND_TICKS = 60 * TICKS_PER_S
#: Each state-file write reserves this many ticks ahead (one second).
RESERVE_AHEAD_TICKS = TICKS_PER_S
#: Unsigned messages a signing party still accepts (see the module docstring).
UNSIGNED_ALLOWED_MSGIDS = frozenset({109, 166, 246, 247})
REFUSAL_REASONS = ("unsigned", "bad_signature", "replay", "stale_timestamp")
STATE_VERSION = 1
_MAX_TIMESTAMP = (1 << 48) - 1


class SigningStateError(ValueError):
    """A signing state file that cannot be read or written; the message names the file."""


def timestamp_at(unix_s: float) -> int:
    """The signing timestamp (10 us ticks since 2015-01-01) of Unix time ``unix_s``."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S))


def default_state_path(key_file: str | os.PathLike[str], role: str) -> Path:
    """Where the state of ``role`` (e.g. ``sitl``, ``link-udpin-14540``) lives by default:
    next to the key file, ``<key file>.<role>.state``. Each process needs its own."""
    key = Path(key_file)
    safe = "".join(c if c.isalnum() or c in "-_." else "-" for c in role)
    return key.with_name(f"{key.name}.{safe}.state")


class TimestampStore:
    """The persisted signing high-water mark; ``path=None`` keeps it in memory only."""

    def __init__(self, path: str | os.PathLike[str] | None, reserve_ticks: int = RESERVE_AHEAD_TICKS) -> None:
        self.path = Path(path) if path is not None else None
        self.reserve_ticks = reserve_ticks
        self.writes = 0
        self._lock = threading.Lock()
        self.loaded = self._read() if self.path is not None else 0
        self.saved = self.loaded

    def _read(self) -> int:
        assert self.path is not None
        try:
            info = self.path.stat()
        except FileNotFoundError:
            if not self.path.parent.is_dir():
                raise SigningStateError(f"signing state file {self.path}: directory {self.path.parent} "
                                        "does not exist") from None
            log.info("signing state %s does not exist yet; starting from the clock", self.path)
            return 0
        if not stat.S_ISREG(info.st_mode):
            raise SigningStateError(f"signing state file {self.path} is not a regular file")
        mode = stat.S_IMODE(info.st_mode)
        if mode & 0o022:
            raise SigningStateError(f"signing state file {self.path} has mode {mode:04o}, writable by group or "
                                    f"others (who could reopen replays); run: chmod 600 {self.path}")
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            value = data["timestamp"]
            if data.get("version") != STATE_VERSION or not isinstance(value, int) or not 0 <= value <= _MAX_TIMESTAMP:
                raise ValueError(f"expected version {STATE_VERSION} and a 48-bit integer timestamp")
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise SigningStateError(f"signing state file {self.path} is unreadable ({exc}); delete it only if "
                                    "no frame signed with this key can be replayed") from None
        return value

    def reserve(self, timestamp: int) -> None:
        """Make sure the persisted mark is at least ``timestamp`` (writing ahead if needed)."""
        if timestamp <= self.saved:
            return
        with self._lock:
            if timestamp > self.saved:
                self._write(min(_MAX_TIMESTAMP, timestamp + self.reserve_ticks))

    def _write(self, value: int) -> None:
        if self.path is not None:
            temp = self.path.with_name(f".{self.path.name}.{secrets.token_hex(4)}.tmp")
            try:
                fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                with os.fdopen(fd, "w", encoding="utf-8") as handle:
                    json.dump({"version": STATE_VERSION, "timestamp": value}, handle)
                    handle.flush()
                    os.fsync(handle.fileno())
                os.replace(temp, self.path)
            except OSError as exc:
                temp.unlink(missing_ok=True)
                raise SigningStateError(f"signing state file {self.path}: cannot write: {exc.strerror}") from None
            self.writes += 1
        self.saved = value


class SigningSession:
    """Signing state of one party, shared by its encoder and its decoders (pymavlink objects).

    ``refusals`` counts refused frames by reason (pass a Counter to count into it);
    ``accepted_unsigned`` counts allow-listed unsigned frames. All checks run under
    :attr:`lock`; senders on another thread hold it while packing (:meth:`before_send`).
    """

    def __init__(self, key: bytes, store: TimestampStore, *, link_id: int | None = 0,
                 allow_unsigned_msgids: frozenset[int] = UNSIGNED_ALLOWED_MSGIDS, accept_unsigned: bool = False,
                 clock: Callable[[], float] = time.time, refusals: Counter[str] | None = None) -> None:
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
            raise SigningKeyError(f"signing key must be {KEY_LEN} bytes")
        self.key, self.store, self.link_id = bytes(key), store, link_id
        self.allow_unsigned_msgids, self.accept_unsigned = allow_unsigned_msgids, accept_unsigned
        self.clock = clock
        self.refusals: Counter[str] = refusals if refusals is not None else Counter()
        self.accepted_unsigned = 0
        self.floor = store.loaded
        self.lock = threading.RLock()
        self.signing: Any = None
        self._pending: str | None = None
        self._last_refusal: str | None = None

    def initial_timestamp(self) -> int:
        """Where our own timestamp starts: above the persisted mark and at least the clock."""
        return max(self.store.loaded + 1, timestamp_at(self.clock()))

    def attach(self, mav: Any) -> None:
        """Sign with and check on pymavlink ``MAVLink`` object ``mav``. The first one attached
        lends its ``signing`` object (configured here unless it already has our key); the
        others share it, so streams and timestamps are common to all of them."""
        if self.signing is None:
            signing = mav.signing
            if signing.secret_key != self.key:
                signing.secret_key = self.key
                signing.timestamp = self.initial_timestamp()
                if self.link_id is not None:
                    signing.link_id = self.link_id
            signing.sign_outgoing = True
            signing.timestamp = max(signing.timestamp, self.initial_timestamp())
            signing.allow_unsigned_callback = self._allow_unsigned
            self.signing = signing
            self.store.reserve(signing.timestamp)
        else:
            mav.signing = self.signing
        original = type(mav).check_signature.__get__(mav)
        mav.check_signature = lambda msgbuf, sysid, compid: self._check(original, msgbuf, sysid, compid)

    def before_send(self, n_frames: int = 1) -> None:
        """Call under :attr:`lock` before packing ``n_frames``: the timestamp catches up with
        the clock, and the store holds every timestamp about to be used."""
        signing = self.signing
        signing.timestamp = max(signing.timestamp, timestamp_at(self.clock()))
        self.store.reserve(signing.timestamp + n_frames)

    def take_refusal(self) -> str | None:
        """The reason of the last refusal not taken yet (for a decoder's own counters)."""
        reason, self._last_refusal = self._last_refusal, None
        return reason

    def _refuse(self, reason: str) -> bool:
        self._pending = reason
        return False

    def _check(self, original: Callable[[bytearray, int, int], bool], msgbuf: bytearray, sysid: int,
               compid: int) -> bool:
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (link_id, sysid, compid)
        with self.lock:
            self._pending = None
            streams = self.signing.stream_timestamps
            previous = streams.get(stream)
            if timestamp <= self.floor or (previous is not None and timestamp <= previous):
                return self._refuse("replay")
            if previous is None and timestamp + NEW_STREAM_MAX_BEHIND_TICKS < self.signing.timestamp:
                return self._refuse("stale_timestamp")
            if not original(msgbuf, sysid, compid):
                if previous is None:
                    streams.pop(stream, None)
                else:
                    streams[stream] = previous
                return self._refuse("bad_signature")
            self.store.reserve(self.signing.timestamp)
            return True

    def _allow_unsigned(self, _mav: Any, msgid: int) -> bool:
        """pymavlink's callback for a frame not signed or whose check failed."""
        reason, self._pending = self._pending or "unsigned", None
        if reason == "unsigned" and (self.accept_unsigned or msgid in self.allow_unsigned_msgids):
            self.accepted_unsigned += 1
            return True
        self.refusals[reason] += 1
        self._last_refusal = reason
        return False
