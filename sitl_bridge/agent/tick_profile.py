"""An opt-in profile of an agent's decision steps (issue 15: measure before cutting).

With ``SWARMSEARCH_AGENT_PROFILE_DIR=DIR`` in its environment (the launcher's children inherit
it: ``swarmsearch swarm`` and ``swarmsearch bench swarm`` profile every agent), each agent runs
its decision steps under :mod:`cProfile` and writes ``DIR/agent<uav>.prof`` when it ends, only
the steps: take-off, the link's and zenoh's threads and the interpreter's start are left out.
Read one with ``python -m pstats DIR/agent3.prof`` (``sort cumulative``, ``stats 30``). The
profiler costs about as much again as the steps it measures: the latencies of a profiled run
are not the run's figures.
"""

from __future__ import annotations

import cProfile
import logging
import os
from pathlib import Path
from types import TracebackType

log = logging.getLogger(__name__)
#: The environment variable naming the folder the profiles go to (unset or empty: no profile).
PROFILE_DIR_ENV = "SWARMSEARCH_AGENT_PROFILE_DIR"


class TickProfiler:
    """A context manager around each decision step: profiles it when ``directory`` is given
    (default: :data:`PROFILE_DIR_ENV`), else does nothing; :meth:`dump` writes the profile."""

    def __init__(self, uav: int, directory: str | None = None) -> None:
        folder = directory if directory is not None else os.environ.get(PROFILE_DIR_ENV, "")
        self.path = Path(folder) / f"agent{uav}.prof" if folder else None
        self._profile = cProfile.Profile() if self.path is not None else None

    def __enter__(self) -> TickProfiler:
        if self._profile is not None:
            self._profile.enable()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._profile is not None:
            self._profile.disable()

    def dump(self) -> Path | None:
        """Write the profile (None when not profiling or the folder cannot be written: logged)."""
        if self._profile is None or self.path is None:
            return None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._profile.dump_stats(str(self.path))
        except OSError as exc:
            log.warning("could not write the decision profile %s: %s", self.path, exc)
            return None
        log.info("decision profile written to %s", self.path)
        return self.path
