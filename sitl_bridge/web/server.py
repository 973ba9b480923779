"""The page's server: static files over HTTP and JSON messages over one WebSocket per page.

Built on ``websockets`` (the ``web`` extra) alone: its ``process_request`` hook answers the
plain HTTP requests (the page, its script, the vendored three.js) and ``/ws`` upgrades to a
WebSocket, so one port, one event loop and no web framework serve both. The loop runs on its
own thread: callers on any thread hand messages to :meth:`PageServer.broadcast`, which sends
each to every open page (several browsers may watch at once; a slow one is skipped by
``websockets.broadcast``, never waited for).

The listening socket is bound in the constructor, so a port in use is a
:class:`PortInUseError` before anything else starts. Loopback is the default address: the
page shows the swarm's ground truth, which nobody outside the machine needs to read.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import json
import logging
import mimetypes
import socket
import threading
from collections.abc import Callable
from http import HTTPStatus
from pathlib import Path
from typing import Any

from sitl_bridge.web.address import DEFAULT_HOST, DEFAULT_PORT

log = logging.getLogger(__name__)
#: websockets' own log (one INFO line per HTTP request): warnings and errors only
_WEBSOCKETS_LOG = logging.getLogger(__name__ + ".websockets")
_WEBSOCKETS_LOG.setLevel(logging.WARNING)

STATIC_DIR = Path(__file__).resolve().parent / "static"
WEBSOCKET_PATH = "/ws"
_CONTENT_TYPES = {".js": "text/javascript; charset=utf-8", ".html": "text/html; charset=utf-8",
                  ".css": "text/css; charset=utf-8", ".md": "text/plain; charset=utf-8"}


class PortInUseError(OSError):
    """The page's TCP port is taken (another server, or another ``swarmsearch web``)."""


def bind_listening_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to (host, port) and listening; port 0 picks a free one.
    Raises PortInUseError naming the port, OSError for other failures (bad address)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a TIME_WAIT is no reason to fail
    try:
        sock.bind((host, port))
        sock.listen(64)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise PortInUseError(f"port {port} on {host} is already in use: stop what holds it or choose another "
                                 "with --port (0 picks a free one)") from None
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock


def _static_file(url_path: str, root: Path = STATIC_DIR) -> Path | None:
    """The file under ``root`` that ``url_path`` names ("/" is index.html), or None (missing,
    or outside ``root``)."""
    rel = url_path.split("?", 1)[0].lstrip("/") or "index.html"
    path = (root / rel).resolve()
    if not path.is_relative_to(root) or not path.is_file():
        return None
    return path


class PageServer:
    """Serves the page and pushes messages to every open page (see the module docstring).

    greeting: called on the server's thread for each new page; returns the messages it gets
    first (e.g. ``hello`` and the latest world), in order.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 greeting: Callable[[], list[dict[str, Any]]] = list, static_dir: Path = STATIC_DIR) -> None:
        try:
            import websockets  # noqa: F401 - checked here, before the port is bound
        except ImportError:
            raise OSError("the web page needs the 'web' extra: pip install 'swarmsearch[web]'") from None
        self._sock = bind_listening_socket(host, port)
        self.host, self.port = host, self._sock.getsockname()[1]
        self._greeting = greeting
        self._static_dir = static_dir.resolve()
        self._clients: set[Any] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopped: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._failure: BaseException | None = None

    @property
    def url(self) -> str:
        """The page's address, e.g. ``http://127.0.0.1:8765/``."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def client_count(self) -> int:
        """How many pages are connected now."""
        return len(self._clients)

    def set_greeting(self, greeting: Callable[[], list[dict[str, Any]]]) -> None:
        """Replace what a new page gets first (see the class docstring)."""
        self._greeting = greeting

    def start(self) -> PageServer:
        """Serve on a daemon thread; returns once the server accepts connections."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="swarmsearch-web", daemon=True)
            self._thread.start()
            self._ready.wait(10.0)
            if self._failure is not None:
                raise OSError(f"the page server did not start: {self._failure}")
        return self

    def broadcast(self, message: dict[str, Any]) -> None:
        """Send ``message`` (JSON-encoded once) to every open page; callable from any thread."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        text = json.dumps(message, separators=(",", ":"))
        with contextlib.suppress(RuntimeError):  # the loop closed in between: nobody listens any more
            loop.call_soon_threadsafe(self._send_all, text)

    def close(self) -> None:
        """Stop serving, close every page's connection and join the thread."""
        loop, stopped = self._loop, self._stopped
        if loop is not None and stopped is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(stopped.set)
        if self._thread is not None:
            self._thread.join(10.0)
        else:
            self._sock.close()

    def __enter__(self) -> PageServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the server's thread

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as exc:  # reported to start(), or logged when it fails later
            self._failure = exc
            log.exception("the page server failed")
        finally:
            self._ready.set()

    async def _serve(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._stopped = asyncio.Event()
        async with serve(self._page, sock=self._sock, process_request=self._http, max_size=2**16,
                         logger=_WEBSOCKETS_LOG,
                         compression=None):
            self._ready.set()
            await self._stopped.wait()

    def _send_all(self, text: str) -> None:
        from websockets.asyncio.server import broadcast

        broadcast(self._clients, text)

    def _http(self, connection: Any, request: Any) -> Any:
        """Answer plain HTTP requests with static files; let ``/ws`` upgrade (return None)."""
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        if request.path.split("?", 1)[0] == WEBSOCKET_PATH:
            return None
        path = _static_file(request.path, self._static_dir)
        if path is None:
            return connection.respond(HTTPStatus.NOT_FOUND, f"not found: {request.path}\n")
        body = path.read_bytes()
        ctype = _CONTENT_TYPES.get(path.suffix) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Connection", "close")])
        return Response(HTTPStatus.OK.value, HTTPStatus.OK.phrase, headers, body)

    async def _page(self, websocket: Any) -> None:
        """One page's connection: the greeting, then whatever is broadcast, until it leaves."""
        from websockets.exceptions import ConnectionClosed

        try:
            for message in self._greeting():
                await websocket.send(json.dumps(message, separators=(",", ":")))
            self._clients.add(websocket)  # after the greeting: the page reads hello first
            log.info("page connected from %s (%d open)", websocket.remote_address, len(self._clients))
            async for _ in websocket:  # the page sends nothing the server needs
                pass
        except ConnectionClosed:
            pass
        finally:
            self._clients.discard(websocket)
            log.info("page left (%d open)", len(self._clients))
