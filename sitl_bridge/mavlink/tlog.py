"""``.tlog`` files: every MAVLink frame in and out, as pymavlink's tools read them.

Each record is an 8-byte big-endian timestamp (microseconds since the Unix epoch) followed
by one raw frame. The file is unbuffered and each record goes out in one ``write``, so a
killed process loses at most the record being written.
"""

from __future__ import annotations

import struct
from pathlib import Path
from types import TracebackType

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends timestamped frames to ``path`` (created, parent folders too)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb", buffering=0)  # noqa: SIM115 - closed in close()
        self.records = 0

    def write(self, frame: bytes | bytearray, time_unix_us: int) -> None:
        """One record: ``time_unix_us`` then the frame's bytes."""
        self._file.write(_TIMESTAMP.pack(time_unix_us) + frame)
        self.records += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._file.closed

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
