"""The tracker's deferred imports (:mod:`sitl_bridge.tracking.lean_imports`): a flying agent's
process leaves filterpy.stats (and scipy.stats), scipy.optimize's package and numpy.testing /
numpy.f2py unexecuted, never imports torch, and tracks bit-identically to the plain imports;
whatever does use a deferred package gets the real one.

Fresh interpreters, so nothing another test imported hides a regression."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]

#: Submodules that only a real execution of a deferred package (or a plain import) brings in.
HEAVY_SUBMODULES = ("scipy.stats._distn_infrastructure", "filterpy.stats.stats", "scipy.optimize._minimize",
                    "numpy.testing._private.utils", "numpy.f2py.crackfortran", "unittest", "torch")

#: The agent's entry module and its runner, then both trackers over scans with two obstacles
#: (one crossing, one manoeuvring), misses and a false alarm, with a look-ahead as the agent's
#: decision step makes. Prints the estimates (exact, float.hex) and the state of sys.modules.
_PROBE = """
import json, sys
if sys.argv[1] == "eager":  # the plain imports first: nothing can be deferred
    import filterpy.kalman, scipy.optimize, scipy.stats, numpy.testing, numpy.f2py
import sitl_bridge.commands.agent, sitl_bridge.agent.runner
from sim.scenario import load_scenario
from sitl_bridge.bus.messages import RadarDetection
from sitl_bridge.tracking.config import tracker_config_for
from sitl_bridge.tracking.lean_imports import DEFERRED_PACKAGES, is_deferred
from sitl_bridge.tracking.registry import make_tracker

def hexes(a):
    import numpy as np
    return [float(v).hex() for v in np.ravel(a)]

out = {}
for name in ("imm", "cv"):
    tracker = make_tracker(name, tracker_config_for(load_scenario("paper")))
    rows = []
    for k in range(30):
        t = 0.5 * k
        dets = []
        if k % 7 != 3:
            dets.append(RadarDetection("obstacle", (10.0 + 1.5 * t, 5.0, -20.0), 0.5, radius_m=2.0))
        vel_e = 1.0 if k < 15 else -2.0
        dets.append(RadarDetection("obstacle", (-30.0, 40.0 + vel_e * t, -25.0), 0.7, radius_m=3.0))
        if k % 11 == 5:
            dets.append(RadarDetection("obstacle", (80.0, -60.0, -10.0), 0.5))
        tracker.update(t, dets)
        for tr in tracker.predict_to(t + 0.25, confirmed_only=False):
            rows.append([tr.track_id, tr.status, hexes(tr.pos_m), hexes(tr.vel_m_s), hexes(tr.pos_cov_m2),
                         hexes(tr.mode_probs)])
    out[name] = rows
print(json.dumps({"estimates": out, "loaded": [m for m in sys.argv[2:] if m in sys.modules],
                  "deferred": {n: is_deferred(n) for n in DEFERRED_PACKAGES}}))
"""


def _probe(mode: str) -> dict:
    done = subprocess.run([sys.executable, "-c", _PROBE, mode, *HEAVY_SUBMODULES], cwd=REPO,
                          capture_output=True, text=True, timeout=180, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_flying_agents_tracker_leaves_what_it_never_calls_unloaded_and_tracks_as_the_plain_imports() -> None:
    lean, eager = _probe("lean"), _probe("eager")
    assert lean["loaded"] == [], f"loaded on the agent's path: {lean['loaded']}"
    assert all(lean["deferred"].values()), lean["deferred"]
    # the eager run really loaded them (else the comparison below would compare like with like)
    assert set(eager["loaded"]) == set(HEAVY_SUBMODULES) - {"torch"}
    assert not any(eager["deferred"].values())
    for name in ("imm", "cv"):
        assert len(lean["estimates"][name]) > 30  # tracks were made and predicted
        assert lean["estimates"][name] == eager["estimates"][name], f"{name} tracker differs"


_USE = """
import sys
import numpy as np
import sitl_bridge.tracking.tracker
from sitl_bridge.tracking.lean_imports import is_deferred, linear_sum_assignment
import filterpy.stats, filterpy.kalman.kalman_filter as kf_module, scipy.optimize
assert is_deferred("filterpy.stats") and is_deferred("scipy.optimize") and is_deferred("numpy.testing")
assert scipy.optimize.linear_sum_assignment is linear_sum_assignment and not is_deferred("scipy.optimize")
# filterpy's own log-likelihood (through the forwarding logpdf the Kalman module bound) equals scipy's
y, S = np.array([[0.3], [-0.2], [0.1]]), np.diag([0.5, 0.7, 0.9])
lnl = kf_module.logpdf(x=y, cov=S)
assert not is_deferred("filterpy.stats") and filterpy.stats.gaussian(1.0, 2.0, 3.0) > 0
import scipy.stats
assert lnl == scipy.stats.multivariate_normal.logpdf(y.ravel(), None, S, True)
np.testing.assert_array_equal(np.arange(3), [0, 1, 2])
assert not is_deferred("numpy.testing") and "numpy.testing._private.utils" in sys.modules
print("ok")
"""


def test_whatever_uses_a_deferred_package_gets_the_real_one() -> None:
    done = subprocess.run([sys.executable, "-c", _USE], cwd=REPO, capture_output=True, text=True, timeout=180,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
