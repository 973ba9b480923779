"""Moving targets' tracks on the page, in headless Chromium, from world truth published over a
real zenoh session: a target that moves draws its track, a static one does not."""

from __future__ import annotations

import pytest

from sitl_bridge.bus.config import zenoh_config
from sitl_bridge.bus.messages import TargetTruth, VehicleTruth, WorldMessage, encode, world_key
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


def test_the_page_draws_a_moving_targets_track_and_no_track_for_a_static_one() -> None:
    import zenoh

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    publisher = zenoh.open(zenoh_config(listen=[endpoint], multicast_scouting=False))
    watcher = SwarmWatcher("tracks", config=zenoh_config(connect=[endpoint], multicast_scouting=False)).open()
    page = LivePage("127.0.0.1", 0).start(watcher, box_m=(140.0, 140.0, 30.0), endpoints=endpoint)
    sent = iter(range(100_000))

    def world(k: int) -> WorldMessage:
        moving = (20.0 + 1.5 * k, 30.0 + 0.5 * k, -15.0)  # 1.6 m per message: well above the page's 0.2 m
        return WorldMessage(stamp_s=100.0 + 0.5 * k, vehicles=(VehicleTruth(0, (10.0, 10.0, -20.0), (0.0, 0.0, 0.0)),),
                            targets=(TargetTruth(moving, False), TargetTruth((100.0, 100.0, -15.0), False)))

    try:
        with HeadlessPage(page.url) as browser:
            def points() -> list[int] | None:
                publisher.put(world_key("tracks"), encode(world(next(sent) % 60)))
                counts = browser.evaluate("window.swarmsearchView ? window.swarmsearchView.targetTrackPoints() : []")
                return counts if len(counts) == 2 and counts[0] >= 5 else None

            moving, static = wait_until(points, 60, lambda: "five points of the moving target's track on the page")
            assert moving >= 5 and static <= 1
    finally:
        page.close()
        watcher.close()
        publisher.close()
