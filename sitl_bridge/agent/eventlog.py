"""JSON-lines event log: one self-contained JSON object per line, flushed per record, so a
process killed with SIGKILL loses at most the record it was writing.

Every record has ``t_s`` (the agent's mission clock, seconds), ``kind`` (``decision``,
``track``, ``link``, ``bus``, ``team``, ``map`` (a full team map sent or merged), ``mission``,
``summary``, ...) and kind-specific fields. NumPy
arrays and scalars are written as lists and numbers; NaN and infinities as null.
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path
from typing import IO, Any

import numpy as np


def _plain(value: Any) -> Any:
    """JSON-ready copy: arrays to lists, numpy scalars to numbers, NaN/inf to None."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


class EventLog:
    """Append-only JSON-lines writer (thread-safe). ``path=None`` keeps records in memory only."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self._lock = threading.Lock()
        self._file: IO[str] | None = None
        self.counts: dict[str, int] = {}
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def write(self, kind: str, t_s: float, **fields: Any) -> None:
        """Append one record."""
        record = {"t_s": round(float(t_s), 6), "kind": kind, **{k: _plain(v) for k, v in fields.items()}}
        line = json.dumps(record, allow_nan=False, default=str, separators=(",", ":"))
        with self._lock:
            self.counts[kind] = self.counts.get(kind, 0) + 1
            if self._file is not None:
                self._file.write(line + "\n")
                self._file.flush()

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """All complete records of a log; a torn last line (after a kill) is skipped."""
    records = []
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return records
