"""A vehicle's serial port, as on hardware: a pseudo-terminal paced to a baud rate.

A hardware-in-the-loop agent talks to its flight controller over a UART (USB at 921600
baud, a telemetry radio at 57600). :class:`SerialPtyLink` gives a simulated vehicle such a
port: ``os.openpty`` in raw mode, the slave's path (``/dev/pts/N``) is what a client opens
(``serial:///dev/pts/N:57600``). Bytes are paced both ways at ``baud / 10`` bytes per second
(8N1: ten bit times a byte): a writer thread drains the outgoing queue at that rate, and the
reader takes no more than the rate allows, so a client that writes faster blocks in its
write as it would on a real UART. What does not fit in :data:`QUEUE_SECONDS` of the link's
capacity is dropped whole (frame by frame, as a radio's full buffer does) and counted.

The link has the interface of :class:`~sitl_bridge.sitl.udp_link.UdpLink` that the server
uses (``sock``, ``receive``, ``send``, ``note_peer``, ``expire_peers``, ``close``); a byte
stream has no datagrams, so :meth:`receive` cuts the stream into whole MAVLink frames
(by the header's payload length) and hands each to the decoder as one "datagram".
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import threading
import time
import tty

log = logging.getLogger(__name__)

#: Outgoing bytes beyond this many seconds of the link's capacity are dropped.
QUEUE_SECONDS = 1.0
#: The writer thread's pacing step, s.
WRITE_STEP_S = 0.005
_V1, _V2 = 0xFE, 0xFD
_MAX_FRAME = 280


def frame_length(buffer: bytes | bytearray, start: int) -> int | None:
    """Length of the MAVLink frame starting at ``buffer[start]`` (a v1 or v2 marker), or None
    while its header is incomplete."""
    marker = buffer[start]
    if marker == _V1:
        return None if len(buffer) - start < 2 else 6 + buffer[start + 1] + 2
    if len(buffer) - start < 3:
        return None
    signed = buffer[start + 2] & 0x01
    return 10 + buffer[start + 1] + 2 + (13 if signed else 0)


class SerialPtyLink:
    """One vehicle's serial port on a pseudo-terminal, paced at ``baud`` (see module docstring)."""

    def __init__(self, name: str, baud: int) -> None:
        if baud <= 0:
            raise ValueError(f"serial baud rate must be positive, got {baud}")
        self.name, self.baud = name, baud
        self.bytes_per_s = baud / 10.0
        self.master_fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd)
        os.set_blocking(self.master_fd, False)
        self.device = os.ttyname(self._slave_fd)
        self.sock = self  # the server's selector registers link.sock
        self.targets: list[str] = [self.device]
        self.datagrams_sent = self.datagrams_received = self.send_errors = 0
        self.bytes_sent = self.bytes_received = self.bytes_dropped = 0
        self._out = bytearray()
        self._in = bytearray()
        self._lock = threading.Condition()
        self._closed = False
        self._read_budget, self._read_at = 0.0, time.monotonic()
        self._writer = threading.Thread(target=self._write_loop, name=f"{name}-writer", daemon=True)
        self._writer.start()

    @property
    def local_address(self) -> tuple[str, int]:
        return (self.device, self.baud)

    def fileno(self) -> int:
        return self.master_fd

    def note_peer(self, addr: object, now_s: float) -> None:
        """A serial line has one peer: nothing to remember."""

    def expire_peers(self, now_s: float) -> None:
        """A serial line has one peer: nothing to forget."""

    # ------------------------------------------------------------------ sending

    def send(self, data: bytes | bytearray) -> None:
        """Queue ``data`` (whole frames) for the paced writer; dropped whole if the queue is full."""
        with self._lock:
            if self._closed:
                return
            if len(self._out) + len(data) > self.bytes_per_s * QUEUE_SECONDS:
                self.bytes_dropped += len(data)
                self.send_errors += 1
                return
            self._out += data
            self.datagrams_sent += 1
            self._lock.notify()

    def _write_loop(self) -> None:
        budget, last = 0.0, time.monotonic()
        while True:
            with self._lock:
                while not self._out and not self._closed:
                    self._lock.wait(0.5)
                    budget, last = 0.0, time.monotonic()
                if self._closed:
                    return
            time.sleep(WRITE_STEP_S)
            now = time.monotonic()
            budget = min(budget + (now - last) * self.bytes_per_s, self.bytes_per_s * WRITE_STEP_S * 4)
            last = now
            with self._lock:
                count = min(int(budget), len(self._out))
                if count <= 0:
                    continue
                try:
                    written = os.write(self.master_fd, self._out[:count])
                except BlockingIOError:
                    written = 0  # nobody reads the slave: the pty buffer is full
                except OSError as exc:
                    if exc.errno != errno.EIO:
                        log.debug("%s: write failed: %s", self.name, exc)
                    written = 0
                del self._out[:written]
                self.bytes_sent += written
                budget -= written

    # ------------------------------------------------------------------ receiving

    def receive(self, max_datagrams: int = 256) -> list[tuple[bytes, str]]:
        """Whole MAVLink frames read so far (each as one datagram), at most the baud rate's worth."""
        now = time.monotonic()
        self._read_budget = min(self._read_budget + (now - self._read_at) * self.bytes_per_s, self.bytes_per_s)
        self._read_at = now
        allowed = int(self._read_budget)
        if allowed > 0:
            try:
                data = os.read(self.master_fd, allowed)
            except (BlockingIOError, InterruptedError):
                data = b""
            except OSError as exc:  # EIO: no process has the slave open
                log.debug("%s: read failed: %s", self.name, exc)
                data = b""
            self._read_budget -= len(data)
            self.bytes_received += len(data)
            self._in += data
        return self._frames(max_datagrams)

    def _frames(self, max_frames: int) -> list[tuple[bytes, str]]:
        out: list[tuple[bytes, str]] = []
        buf = self._in
        start = 0
        while len(out) < max_frames and start < len(buf):
            if buf[start] not in (_V1, _V2):
                nxt = [i for i in (buf.find(_V1, start), buf.find(_V2, start)) if i >= 0]
                end = min(nxt) if nxt else len(buf)
                out.append((bytes(buf[start:end]), self.device))  # the decoder counts the garbage
                start = end
                continue
            length = frame_length(buf, start)
            if length is None or len(buf) - start < min(length, _MAX_FRAME):
                break
            out.append((bytes(buf[start:start + length]), self.device))
            start += length
        del buf[:start]
        self.datagrams_received += len(out)
        return out

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        if self._writer.is_alive() and self._writer is not threading.current_thread():
            self._writer.join(timeout=2.0)
        for fd in (self.master_fd, self._slave_fd):
            with contextlib.suppress(OSError):
                os.close(fd)
