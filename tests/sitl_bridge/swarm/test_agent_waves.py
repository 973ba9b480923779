"""The launcher's wave start (sitl_bridge/swarm/agent_waves.py) with real child processes: a
wave starts only once every agent of the one before reported ``link connected`` or exited."""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl_bridge.swarm.agent_waves import DEFAULT_WAVE_UAVS, WAVES_ABOVE_UAVS, has_connected, start_in_waves, wave_size
from sitl_bridge.swarm.processes import ProcessGroupSet
from tests.harness.waiting import wait_until

pytestmark = pytest.mark.timeout(120)

# a stand-in agent (argv: LOG GO): logs its start, blocks reading the named pipe GO until the
# test opens and closes it, logs "connected", then waits for a signal (the test stops it)
FAKE_AGENT = """
import json, pathlib, signal, sys
log, go = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
log.write_text(json.dumps({"t_s": 0.0, "kind": "policy", "event": "start"}) + "\\n")
with open(go) as pipe:
    pipe.read()
with log.open("a") as f:
    f.write(json.dumps({"t_s": 1.0, "kind": "link", "event": "connected"}) + "\\n")
signal.pause()
"""


def test_wave_sizes_and_their_errors() -> None:
    assert wave_size(None, WAVES_ABOVE_UAVS) == WAVES_ABOVE_UAVS
    assert wave_size(None, 32) == DEFAULT_WAVE_UAVS
    assert wave_size(0, 32) == 32 and wave_size(4, 32) == 4 and wave_size(50, 8) == 8
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="--agent-wave"):
            wave_size(bad, 8)  # type: ignore[arg-type]


def test_has_connected_reads_the_agent_log(tmp_path: Path) -> None:
    log = tmp_path / "agent0.jsonl"
    assert not has_connected(log)
    log.write_text(json.dumps({"t_s": 0.0, "kind": "link", "event": "link lost: not commanding"}) + "\n")
    assert not has_connected(log)
    with log.open("a") as f:
        f.write(json.dumps({"t_s": 1.0, "kind": "link", "event": "connected"}) + "\n" + '{"t_s": 2.0, "ki')  # torn
    assert has_connected(log)


def test_the_second_wave_waits_for_the_first_to_connect(tmp_path: Path) -> None:
    go = [tmp_path / f"go{i}" for i in range(4)]
    for pipe in go:
        os.mkfifo(pipe)
    polls = {"n": 0}

    def keep_waiting() -> bool:
        polls["n"] += 1
        return True

    with ProcessGroupSet() as children:
        def start_agent(i: int):
            return children.start(f"agent{i}", [sys.executable, "-c", FAKE_AGENT, str(tmp_path / f"agent{i}.jsonl"),
                                                str(go[i])], tmp_path / f"agent{i}.out")

        result: dict = {}
        starter = threading.Thread(target=lambda: result.update(agents=start_in_waves(
            4, 2, start_agent, lambda i: tmp_path / f"agent{i}.jsonl", keep_waiting)), daemon=True)
        starter.start()
        # the first wave is up but has not connected: however often the starter looks, no third agent
        wait_until(lambda: polls["n"] >= 10, 60, "the starter polling the first wave")
        assert len(children.children) == 2
        released_s = time.monotonic()
        for pipe in go[:2]:  # opening blocks until that agent reads; closing lets it connect
            os.close(os.open(pipe, os.O_WRONLY))
        starter.join(60)
        assert not starter.is_alive() and len(result["agents"]) == 4
        assert [c.name for c in result["agents"]] == ["agent0", "agent1", "agent2", "agent3"]
        assert min(c.started_s for c in result["agents"][2:]) >= released_s
        children.stop(list(children.children), grace_s=1.0)


def test_an_exited_agent_does_not_hold_the_next_wave(tmp_path: Path) -> None:
    with ProcessGroupSet() as children:
        agents = start_in_waves(
            2, 1, lambda i: children.start(f"agent{i}", [sys.executable, "-c", "raise SystemExit(2)"],
                                           tmp_path / f"agent{i}.out"),
            lambda i: tmp_path / f"agent{i}.jsonl", lambda: True, timeout_s=60.0)
        assert len(agents) == 2
        children.stop(list(children.children), grace_s=1.0)
