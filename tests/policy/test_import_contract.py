"""The import contract: nothing an agent process imports pulls in torch or matplotlib.

An agent (``swarmsearch agent``, one process per UAV) acts through :mod:`policy.runtime`;
torch costs about 0.5 GB a process. A fresh interpreter imports every module of the packages
on the agent's path, one after the other, builds the ``swarmsearch`` parser (which imports
every command module and runs its ``add_arguments``), and reports the first module after
which a forbidden package showed up in ``sys.modules``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: Every module under these packages is imported (the agent's path, the simulator, the CLI).
AGENT_PACKAGES = (
    "sitl_bridge.agent", "sitl_bridge.links", "sitl_bridge.bus", "sitl_bridge.tracking", "sitl_bridge.mavlink",
    "sitl_bridge.sitl", "sitl_bridge.autopilot", "sitl_bridge.commands", "policy.runtime", "policy.baselines",
    "sim",
)
#: Single modules on the same path.
AGENT_MODULES = ("sitl_bridge.cli", "policy.rollout", "policy.evaluate", "policy.policy_controller",
                 "policy.controllers", "policy.deployable_controller")
FORBIDDEN = ("torch", "matplotlib")

_PROBE = """
import importlib, json, pkgutil, sys
packages, modules, forbidden = json.loads(sys.argv[1])
names = list(modules)
for package in packages:
    root = importlib.import_module(package)
    names.append(package)
    names += [info.name for info in pkgutil.walk_packages(root.__path__, package + ".")
              if not info.name.endswith("__main__")]
first = {}
for name in names:
    importlib.import_module(name)
    for heavy in forbidden:
        if heavy not in first and heavy in sys.modules:
            first[heavy] = name
importlib.import_module("sitl_bridge.cli").build_parser()
for heavy in forbidden:
    if heavy not in first and heavy in sys.modules:
        first[heavy] = "sitl_bridge.cli.build_parser()"
print(json.dumps({"imported": names, "first_importer": first}))
"""


def test_no_module_on_the_agent_path_imports_torch_or_matplotlib() -> None:
    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps([AGENT_PACKAGES, AGENT_MODULES, FORBIDDEN])],
                          cwd=REPO, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    imported = set(report["imported"])
    # the walk really covered the agent's own modules (a broken walk would pass vacuously)
    assert {"sitl_bridge.agent.runner", "sitl_bridge.links.factory", "sitl_bridge.bus.session",
            "policy.runtime.numpy_runtime", "sim.env", "sitl_bridge.commands.agent"} <= imported
    assert len(imported) > 60
    assert report["first_importer"] == {}, f"imported after these modules: {report['first_importer']}"
