"""Bad artifacts and bad zenoh configuration given to ``swarmsearch agent`` (issue 6, "Faults").

A real simulated vehicle listens for the agent (server in a thread, tlog on). Each bad input
makes the agent process end with exit code 2 and one clear line on stderr naming what is
wrong (the file, the field, the endpoint), before anything reaches the vehicle: its tlog holds
no frame from any client and it never armed. Already covered elsewhere, not repeated here:
artifact refusal in the library (tests/policy/runtime/test_artifact.py), scenario validation
(tests/sim/test_scenario.py), zenoh configuration errors of the bus (test_bus.py).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from policy.runtime.artifact import resolve_policy_path
from sitl_bridge.swarm.tlogs import read_tlog
from tests.harness.ports import free_udp_port
from tests.harness.sitl_harness import running_sitl
from tests.harness.swarm_harness import REPO

pytestmark = [pytest.mark.network, pytest.mark.timeout(180)]


def _cases(tmp: Path) -> dict[str, tuple[list[str], list[str]]]:
    """name -> (extra agent arguments, fragments the one error line must hold)."""
    good = resolve_policy_path("paper").read_bytes()
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF
    (tmp / "flipped.npz").write_bytes(bytes(flipped))
    (tmp / "truncated.npz").write_bytes(good[: len(good) // 3])
    (tmp / "text.npz").write_text("not a policy\n")
    return {
        "corrupt policy": (["--policy", str(tmp / "flipped.npz")], ["flipped.npz", "corrupt"]),
        "truncated policy": (["--policy", str(tmp / "truncated.npz")], ["truncated.npz", "corrupt"]),
        "not a policy": (["--policy", str(tmp / "text.npz")], ["text.npz", "corrupt"]),
        "missing policy": (["--policy", str(tmp / "nowhere.npz")], ["nowhere.npz", "no such policy file"]),
        "mismatched policy": (["--scenario", "large", "--uav", "0", "--policy", "paper"],
                              ["paper.npz", "action set 'paper5'", "'axis6+hover'"]),
        "missing zenoh config": (["--policy", "paper", "--zenoh-config", str(tmp / "absent.json5")],
                                 ["absent.json5", "does not exist"]),
        "bad zenoh endpoint": (["--policy", "paper", "--zenoh-connect", "no-such-endpoint"],
                               ["connect/endpoints", "no-such-endpoint"]),
        "bad zenoh listen port": (["--policy", "paper", "--zenoh-listen", "tcp/127.0.0.1:99999"],
                                  ["cannot open the zenoh session", "tcp/127.0.0.1:99999"]),
    }


def test_bad_artifacts_and_zenoh_config_are_refused_before_arming(tmp_path: Path) -> None:
    port = free_udp_port()
    cases = _cases(tmp_path)
    with running_sitl([port], tlog_dir=tmp_path / "tlogs") as server:
        procs = {}
        for name, (extra, _) in cases.items():
            argv = [sys.executable, "-m", "sitl_bridge", "agent", "--uav", "0", "--connect",
                    f"udpin://127.0.0.1:{port}", "--swarm-id", "faults-bad-config", "--no-multicast", *extra]
            procs[name] = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            results = {name: (p.wait(120), *p.communicate()) for name, p in procs.items()}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait(10)
        armed = server.fleet.autopilots[0].state.armed
    for name, (code, out, err) in results.items():
        lines = err.strip().splitlines()
        assert code == 2, (name, code, err)
        assert len(lines) == 1 and lines[0].startswith("swarmsearch agent: error: "), (name, err)
        for fragment in cases[name][1]:
            assert fragment in lines[0], (name, fragment, lines[0])
        assert out == "", (name, out)
    tlog = read_tlog(tmp_path / "tlogs" / "vehicle1.tlog", 1)
    assert tlog.frames > 0  # the vehicle itself was talking all along
    assert tlog.frames_received == 0 and tlog.commands_received == {} and not armed
