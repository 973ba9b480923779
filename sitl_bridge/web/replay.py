"""Replay of a finished run: its recorded world truth (``world.jsonl``) served to the page,
which plays it with a time slider.

A run folder of ``swarmsearch swarm`` holds ``world.jsonl`` (one ``swarmsearch.world/1``
object per line, as on the bus) and ``report.json`` (its scenario and swarm id). The page
gets the whole recording at once and plays it locally at ``speed`` simulated seconds per
wall second, so each watcher seeks on its own. Team messages are not recorded: a replayed
UAV shows its truth, not what it knew.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl_bridge.bus.topics import world_key
from sitl_bridge.swarm.report import read_world_log
from sitl_bridge.web import pages
from sitl_bridge.web.scenario_box import scenario_box_m

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Recording:
    """A run's world truth: ``worlds`` (world objects in order), ``refused`` (lines that did not
    decode), the ``swarm_id`` and ``scenario`` its report names (or the folder's name / None)."""

    worlds: list[dict[str, Any]]
    refused: int
    swarm_id: str
    scenario: str | None
    clock_origin_s: float | None


def load_recording(run_dir: Path) -> Recording:
    """Read ``run_dir``/world.jsonl (and report.json if there). Raises FileNotFoundError
    (no world.jsonl) or ValueError (no world message in it)."""
    path = Path(run_dir) / "world.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no recorded world truth (is {run_dir} a `swarmsearch swarm` run folder?)")
    messages, refused = read_world_log(path)
    if not messages:
        raise ValueError(f"{path}: no valid world message to replay ({refused} line(s) refused)")
    if refused:
        log.warning("%s: %d line(s) did not decode and are left out", path, refused)
    report_path = Path(run_dir) / "report.json"
    report: dict[str, Any] = {}
    if report_path.is_file():
        try:
            report = json.loads(report_path.read_text(encoding="utf-8"))
        except ValueError:
            log.warning("%s is not valid JSON: replaying without it", report_path)
    run = report.get("run") or {}
    return Recording(worlds=[m.to_json() for m in messages], refused=refused,
                     swarm_id=str(run.get("swarm_id") or Path(run_dir).resolve().name),
                     scenario=report.get("scenario"), clock_origin_s=run.get("clock_epoch_unix_s"))


def replay_greeting(recording: Recording, *, speed: float, scenario: str | None = None) -> list[dict[str, Any]]:
    """The two messages a replay page gets: ``hello`` (mode replay) and the ``recording``.
    scenario: overrides the one the report names (its box is drawn)."""
    name = scenario or recording.scenario
    try:
        box = scenario_box_m(name)
    except ValueError as exc:
        log.warning("scenario %r: %s; the page spans what the world holds", name, exc)
        box = None
    try:
        key = world_key(recording.swarm_id)
    except ValueError:  # a folder name that is no swarm id: the key is only shown
        key = "(recorded)"
    hello = pages.hello(mode="replay", swarm_id=recording.swarm_id, world_key=key,
                        box_m=box, clock_origin_s=recording.clock_origin_s, speed=speed)
    return [hello, pages.recording(recording.worlds, recording.refused)]
