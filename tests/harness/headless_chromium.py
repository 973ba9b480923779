"""Headless Chromium driven over the DevTools protocol, for the web page's tests.

:func:`chromium_path` finds Debian's ``chromium`` (``launch_scripts/setup.sh`` installs it);
:class:`HeadlessPage` starts one browser on a URL in its own temporary profile, evaluates
JavaScript in the page (``evaluate``), and takes PNG screenshots (``screenshot``) that
:func:`decode_png` turns into rows of RGB(A) bytes for pixel statistics. WebGL runs on
SwiftShader (software), so the 3D canvas draws without a GPU.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import shutil
import signal
import struct
import subprocess
import tempfile
import time
import urllib.request
import zlib
from pathlib import Path
from typing import Any

from tests.harness.waiting import wait_until

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def chromium_path() -> str | None:
    """The browser's executable, or None when none is installed."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


class HeadlessPage:
    """One headless browser showing ``url`` (a context manager; width x height CSS pixels)."""

    def __init__(self, url: str, width: int = 1000, height: int = 700) -> None:
        exe = chromium_path()
        if exe is None:
            raise RuntimeError("no chromium on PATH")
        self._profile = tempfile.mkdtemp(prefix="swarmsearch-chromium-")
        self._stderr = Path(self._profile) / "stderr.txt"
        argv = [exe, "--headless", "--no-sandbox", "--no-first-run", "--no-default-browser-check",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-extensions",
                "--remote-debugging-port=0", f"--user-data-dir={self._profile}", f"--window-size={width},{height}",
                url]
        with open(self._stderr, "wb") as stderr:  # the child keeps its own copy of the descriptor
            self._proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
        self._ws: Any = None
        self._stack = contextlib.ExitStack()
        self._next_id = 0

    def __enter__(self) -> HeadlessPage:
        from websockets.sync.client import connect

        port = wait_until(self._devtools_port, 30, lambda: f"chromium's DevTools port ({self._log_tail()})")
        target = wait_until(lambda: self._page_target(port), 15, "chromium's page target")
        self._ws = self._stack.enter_context(connect(target["webSocketDebuggerUrl"], max_size=2**26, open_timeout=10))
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()
        if self._proc.poll() is None:
            os.killpg(self._proc.pid, signal.SIGTERM)
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self._proc.pid, signal.SIGKILL)
                self._proc.wait(10)
        shutil.rmtree(self._profile, ignore_errors=True)

    def _log_tail(self, full: bool = False) -> str:
        try:
            text = self._stderr.read_text(errors="replace")
            return text if full else text[-400:]
        except OSError:
            return ""

    def _devtools_port(self) -> int | None:
        match = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", self._log_tail(full=True))
        return int(match.group(1)) if match else None

    @staticmethod
    def _page_target(port: int) -> dict[str, Any] | None:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as response:
            targets = json.loads(response.read())
        return next((t for t in targets if t.get("type") == "page"), None)

    def command(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result (events in between are skipped)."""
        self._next_id += 1
        self._ws.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            reply = json.loads(self._ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
        raise TimeoutError(f"{method}: no reply in 30 s")

    def navigate(self, url: str) -> None:
        """Open ``url`` in the page (returns once the navigation is committed)."""
        self.command("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (JSON-able values only)."""
        result = self.command("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression!r} raised in the page: {result['exceptionDetails']}")
        return result["result"].get("value")

    def text(self, element_id: str) -> str:
        """The text of the element with ``element_id`` ("" when there is none)."""
        return str(self.evaluate(f"(document.getElementById({element_id!r}) || {{}}).textContent || ''"))

    def screenshot(self, path: Path | None = None, scale: float = 1.0,
                   region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)) -> bytes:
        """A PNG of the viewport, or of ``region`` (x0, y0, x1, y1 as fractions of it), at
        ``scale`` times its CSS size (also written to ``path`` if given)."""
        width, height = self.evaluate("[window.innerWidth, window.innerHeight]")
        x0, y0, x1, y1 = region
        clip = {"x": x0 * width, "y": y0 * height, "width": (x1 - x0) * width, "height": (y1 - y0) * height,
                "scale": scale}
        png = base64.b64decode(self.command("Page.captureScreenshot", format="png", clip=clip)["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return png


def decode_png(png: bytes) -> tuple[int, int, int, list[bytes]]:
    """(width, height, channels, rows) of an 8-bit, non-interlaced RGB or RGBA PNG such as
    Chromium writes; each row is ``width * channels`` bytes."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, header = 8, b"", None
    while pos < len(png):
        length, kind = struct.unpack(">I4s", png[pos:pos + 8])
        data = png[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", data)
        elif kind == b"IDAT":
            idat += data
        elif kind == b"IEND":
            break
    if header is None:
        raise ValueError("PNG without IHDR")
    width, height, depth, colour, _, _, interlace = header
    if depth != 8 or colour not in (2, 6) or interlace:
        raise ValueError(f"unsupported PNG (depth {depth}, colour type {colour}, interlace {interlace})")
    channels = 3 if colour == 2 else 4
    raw, stride = zlib.decompress(idat), width * channels
    rows: list[bytes] = []
    prev = bytearray(stride)
    for y in range(height):
        start = y * (stride + 1)
        kind, line = raw[start], bytearray(raw[start + 1:start + 1 + stride])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if kind == 1:
                line[i] = (line[i] + a) & 0xFF
            elif kind == 2:
                line[i] = (line[i] + b) & 0xFF
            elif kind == 3:
                line[i] = (line[i] + (a + b) // 2) & 0xFF
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 0xFF
        rows.append(bytes(line))
        prev = line
    return width, height, channels, rows


def grey_variance(png: bytes, step: int = 4) -> float:
    """Variance of the grey level over every ``step``-th pixel of a screenshot: ~0 for a
    blank picture, large when something is drawn."""
    width, _height, channels, rows = decode_png(png)
    values = [sum(row[x * channels:x * channels + 3]) / 3.0 for row in rows[::step] for x in range(0, width, step)]
    mean = sum(values) / len(values)
    return sum((v - mean) ** 2 for v in values) / len(values)
