"""The page as a person sees it: headless Chromium opens the live page of a short swarm run
(`swarmsearch swarm --web`), then the replay page of the run it recorded (`swarmsearch replay`).

Each test reads the page's own status text (swarm id, UAV count, targets found) and takes
screenshots of the 3D view: the canvas must be drawn (grey-level variance well above a blank
picture's) and, while the swarm flies, change between two screenshots.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.harness.headless_chromium import HeadlessPage, chromium_path, grey_variance
from tests.harness.swarm_harness import kill_tree, paper_policy, start, swarm_cli
from tests.harness.waiting import wait_until

pytestmark = [
    pytest.mark.network,
    pytest.mark.timeout(300),
    pytest.mark.skipif(chromium_path() is None,
                       reason="no chromium on PATH (launch_scripts/setup.sh installs Debian's chromium as root)"),
]

#: The middle of the viewport: the scenario box is drawn there, no text panel covers it.
VIEW_CENTRE = (0.25, 0.3, 0.75, 0.85)
#: A blank canvas has variance ~0; the box, grid, obstacles and targets give hundreds.
DRAWN_VARIANCE = 20.0
UAVS = 2


def _url(log: Path) -> str:
    match = re.search(r"watch in a browser: (\S+)", log.read_text()) if log.exists() else None
    return match.group(1) if match else ""


@pytest.fixture(scope="module")
def live_swarm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """A short swarm run with --web (stopped by the test once it has looked)."""
    policy = paper_policy(tmp_path_factory.getbasetemp())
    out = tmp_path_factory.mktemp("swarm-web")
    log = out / "launcher.out"
    proc = start(swarm_cli("swarm", "--scenario", "paper", "--vehicles", str(UAVS), "--policy", policy,
                           "--speed", "4", "--web", "--port", "0", "--no-plots", "--timeout-s", "120",
                           "--out", str(out / "run")), log)
    try:
        url = wait_until(lambda: _url(log), 60, lambda: f"the page's address ({log.read_text()[-300:]})")
        swarm_id = re.search(r"swarm id (\S+);", log.read_text()).group(1)
        yield {"proc": proc, "url": url, "swarm_id": swarm_id, "run": out / "run", "shots": out}
    finally:
        if proc.poll() is None:
            kill_tree(proc)


@pytest.fixture(scope="module")
def browser(live_swarm: dict) -> Iterator[HeadlessPage]:
    """One headless browser for both pages (it starts on the live one)."""
    with HeadlessPage(live_swarm["url"]) as page:
        yield page


def _drawn(page: HeadlessPage, path: Path) -> bytes:
    png = page.screenshot(path, scale=0.5, region=VIEW_CENTRE)
    variance = grey_variance(png)
    assert variance > DRAWN_VARIANCE, f"the 3D view looks blank (grey variance {variance:.1f}; see {path})"
    return png


def test_live_page_shows_the_flying_swarm_and_updates(live_swarm: dict, browser: HeadlessPage) -> None:
    swarm_id, page = live_swarm["swarm_id"], browser
    status = wait_until(lambda: "UAVs" in page.text("status") and page.text("status"), 90,
                        lambda: f"the swarm on the page (status {page.text('status')!r})")
    assert swarm_id in status
    assert re.search(rf"\b{UAVS} UAVs · targets found [0-3]/3", status), status
    first_clock = page.text("clock")
    first = _drawn(page, live_swarm["shots"] / "live-1.png")
    wait_until(lambda: page.text("clock") != first_clock, 30, "the page's clock to move on")
    rows = wait_until(lambda: page.evaluate("document.querySelectorAll('#uav-rows tr').length") == UAVS, 10,
                      "one table row per UAV")
    assert rows
    second = wait_until(lambda: (shot := _drawn(page, live_swarm["shots"] / "live-2.png")) != first and shot, 30,
                        "a second screenshot that differs from the first")
    assert second != first
    page.screenshot(live_swarm["shots"] / "live-full.png")
    proc = live_swarm["proc"]
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the launcher stops the swarm and writes the run folder
    assert proc.wait(90) is not None
    assert (live_swarm["run"] / "world.jsonl").stat().st_size > 0


def test_replay_page_plays_the_recorded_run_with_a_time_slider(live_swarm: dict, browser: HeadlessPage) -> None:
    proc = live_swarm["proc"]
    if proc.poll() is None:  # run alone: stop the swarm here
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(90)
    log = live_swarm["shots"] / "replay.out"
    replay = start(swarm_cli("replay", str(live_swarm["run"]), "--speed", "20", "--port", "0"), log)
    try:
        url = wait_until(lambda: _url(log), 60, lambda: f"the replay's address ({log.read_text()[-300:]})")
        page = browser
        page.navigate(url)  # the browser that watched the live page
        status = wait_until(lambda: "UAVs" in page.text("status") and page.text("status"), 60,
                            lambda: f"the replay on the page (status {page.text('status')!r})")
        assert status.startswith(f"replay of swarm {live_swarm['swarm_id']} · {UAVS} UAVs · targets found ")
        frames = int(page.evaluate("document.getElementById('slider').max"))
        assert frames > 10
        _drawn(page, live_swarm["shots"] / "replay-1.png")
        page.evaluate("(() => { const s = document.getElementById('slider'); s.value = '0';"
                      " s.dispatchEvent(new Event('input')); })()")
        start_clock = page.text("clock")
        page.evaluate(f"(() => {{ const s = document.getElementById('slider'); s.value = '{frames}';"
                      " s.dispatchEvent(new Event('input')); })()")
        end_clock = wait_until(lambda: (c := page.text("clock")) != start_clock and c, 10, "the slider to seek")
        assert float(end_clock.split()[2]) > float(start_clock.split()[2])
        assert page.text("play") == "play"  # seeking pauses the playback
        _drawn(page, live_swarm["shots"] / "replay-2.png")
    finally:
        if replay.poll() is None:
            os.killpg(replay.pid, signal.SIGINT)
            try:
                replay.wait(20)
            except subprocess.TimeoutExpired:
                kill_tree(replay)
