"""The page's own words in headless Chromium, fed by a real zenoh publisher: waiting for world
truth (and on which key), then the swarm with a failed UAV marked as such."""

from __future__ import annotations

import pytest

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.messages import (
    TargetTruth,
    TeamMessage,
    VehicleTruth,
    WorldMessage,
    encode,
    team_key,
    world_key,
)
from sitl_bridge.swarm.watch import SwarmWatcher
from sitl_bridge.web.live import LivePage
from tests.harness.headless_chromium import HeadlessPage, chromium_path
from tests.harness.ports import free_tcp_port
from tests.harness.waiting import wait_until

pytestmark = [
    pytest.mark.network,
    pytest.mark.skipif(chromium_path() is None,
                       reason="no chromium on PATH (launch_scripts/setup.sh installs Debian's chromium as root)"),
]


def test_page_waits_then_marks_the_failed_uav() -> None:
    import zenoh

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    publisher = zenoh.open(zenoh_config(listen=[endpoint], multicast_scouting=False))
    watcher = SwarmWatcher("demo", config=zenoh_config(connect=[endpoint], multicast_scouting=False)).open()
    page = LivePage("127.0.0.1", 0).start(watcher, box_m=(140.0, 140.0, 30.0), endpoints=endpoint)
    try:
        with HeadlessPage(page.url) as browser:
            waiting = wait_until(lambda: "waiting for world truth" in browser.text("status") and browser.text("status"),
                                 30, lambda: f"the waiting text (status {browser.text('status')!r})")
            assert waiting.startswith("waiting for world truth on swarmsearch/demo/world")
            assert browser.evaluate("document.querySelectorAll('#uav-rows tr').length") == 0

            still, here = (0.0, 0.0, 0.0), [(20.0, 20.0, -20.0), (60.0, 80.0, -20.0)]
            world = WorldMessage(stamp_s=200.0, vehicles=tuple(VehicleTruth(i, here[i], still) for i in range(2)),
                                 targets=(TargetTruth((130.0, 20.0, -15.0), True),
                                          TargetTruth((20.0, 130.0, -15.0), False)))
            messages = [(team_key("demo", i), TeamMessage(i, 1, 200.0, here[i], still, status))
                        for i, status in enumerate(("searching", "failsafe"))] + [(world_key("demo"), world)]

            def shown() -> str:
                for key, msg in messages:
                    publisher.put(key, encode(msg))
                text = browser.text("status")
                return text if "1 failed" in text else ""

            status = wait_until(shown, 30, lambda: f"the swarm with one failed UAV (status {browser.text('status')!r})")
            assert status == "swarm demo · 2 UAVs · targets found 1/2 · 1 failed"
            row = browser.evaluate("(() => { const r = document.querySelector('#uav-rows tr[data-uav=\"1\"]');"
                                   " return [r.className, r.textContent]; })()")
            assert row[0] == "failed" and "FAILED (failsafe" in row[1]
            assert browser.evaluate("document.querySelector('#uav-rows tr[data-uav=\"0\"]').className") == ""
    finally:
        page.close()
        watcher.close()
        publisher.close()
