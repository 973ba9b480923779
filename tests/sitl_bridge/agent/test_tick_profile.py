"""The opt-in profile of the decision steps (:mod:`sitl_bridge.agent.tick_profile`)."""

from __future__ import annotations

import pstats
from pathlib import Path

import pytest

from sitl_bridge.agent.tick_profile import PROFILE_DIR_ENV, TickProfiler


def _a_decision_step() -> int:
    return sum(i * i for i in range(2000))


def test_the_steps_inside_are_profiled_and_written_per_uav(tmp_path: Path) -> None:
    profiler = TickProfiler(3, str(tmp_path / "profiles"))
    for _ in range(3):
        with profiler:
            _a_decision_step()
    _a_decision_step()  # outside a step: not counted
    path = profiler.dump()
    assert path == tmp_path / "profiles" / "agent3.prof"
    calls = {func[2]: stat[1] for func, stat in pstats.Stats(str(path)).stats.items()}  # type: ignore[attr-defined]
    assert calls["_a_decision_step"] == 3


def test_without_the_variable_nothing_is_profiled_or_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PROFILE_DIR_ENV, raising=False)
    profiler = TickProfiler(0)
    with profiler:
        _a_decision_step()
    assert profiler.dump() is None and not list(tmp_path.iterdir())
    monkeypatch.setenv(PROFILE_DIR_ENV, str(tmp_path))
    assert TickProfiler(5).path == tmp_path / "agent5.prof"


def test_a_folder_that_cannot_be_written_is_logged_not_raised(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    profiler = TickProfiler(1, str(blocker / "sub"))
    with profiler:
        _a_decision_step()
    assert profiler.dump() is None
