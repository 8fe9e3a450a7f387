"""The monitor's web server process: the page, its assets and one WebSocket, on one port.

Started by :class:`~armcosim.gateway.monitor.server.MonitorServer` as
``python -m armcosim.gateway.monitor.worker FD`` with one end of a socket pair
(``FD``) to the loop's process, over which it gets one update per frame
(:class:`~armcosim.gateway.monitor.bridge.Collector`) and to which it forwards the
control requests that passed :func:`~.protocol.parse_request`. Malformed
messages and messages without the token end here: they never reach the process
that runs the arm. When the loop's process goes away (end of file on the pair),
this process closes every connection and exits.

One asyncio event loop serves HTTP ``GET`` for the page (all assets are files of
this package: nothing is loaded from elsewhere) and the WebSocket ``/ws``; each
tab has a sender task that sends what it has not seen after every update (one
binary data frame, :mod:`.frames`; the hello and the replies are JSON text), so a
slow tab only slows itself and a closed one costs nothing.

Security: it answers only requests whose ``Host`` is its own address (DNS
rebinding) and WebSocket handshakes whose ``Origin``, when a browser sends one,
is its own page. Watching needs no token; every control message must carry it.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import ipaddress
import logging
import os
import secrets
import sys
import threading
from dataclasses import dataclass, field
from importlib import resources
from multiprocessing.connection import Connection
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from .. import jsonio
from .hub import Cursor, Hub
from .protocol import ProtocolError, parse_request

log = logging.getLogger("armcosim.monitor.worker")
CURSOR_FIELDS = tuple(f.name for f in dataclasses.fields(Cursor))
REQUEST_TIMEOUT = 15.0  # s the loop's process has to answer a control request
ASSETS = {  # URL path -> (file in static/, content type)
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/monitor.css": ("monitor.css", "text/css; charset=utf-8"),
    "/monitor.js": ("monitor.js", "text/javascript; charset=utf-8"),
}


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP addresses."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _json(msg: dict[str, Any]) -> str:
    return jsonio.dumps(msg, compact=True)


def load_assets() -> dict[str, tuple[bytes, str]]:
    """The page's files, by URL path."""
    root = resources.files("armcosim.gateway.monitor").joinpath("static")
    return {url: (root.joinpath(name).read_bytes(), ctype)
            for url, (name, ctype) in ASSETS.items()}


@dataclass(eq=False)
class _Client:
    ws: ServerConnection
    control: bool
    cursor: Cursor = field(default_factory=Cursor)
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    wake: asyncio.Event = field(default_factory=asyncio.Event)

    async def send(self, message: str | bytes) -> None:
        async with self.lock:
            await self.ws.send(message)


class Worker:
    """The web server of one monitor session (runs in its own process).

    Parameters
    ----------
    conn:
        The connection to the loop's process.
    init:
        ``host``, ``port``, ``token``, ``hello`` (see :func:`.bridge.hello_base`),
        ``spec`` (the robot) and ``allow_any_host``.
    """

    def __init__(self, conn: Connection, init: dict[str, Any]) -> None:
        self.conn = conn
        self.host: str = init["host"]
        self.port: int = init["port"]
        self.token: str = init["token"]
        self.hello: dict[str, Any] = init["hello"]
        self.any_host: bool = bool(init.get("allow_any_host"))
        self.hub = Hub(init["spec"])
        self.assets = load_assets()
        self.clients: set[_Client] = set()
        self.accepted = 0
        self.rejected = 0
        self._allowed_hosts: set[str] = set()
        self._pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._frames: dict[tuple[Any, ...], tuple[bytes | None, tuple[Any, ...]]] = {}
        self._next_id = 0
        self._send_lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None

    # ---- the connection to the loop's process
    def _to_parent(self, msg: dict[str, Any]) -> None:
        with self._send_lock:
            self.conn.send(msg)

    def _stats(self) -> None:
        with contextlib.suppress(OSError):
            self._to_parent({"kind": "stats", "clients": len(self.clients),
                             "accepted": self.accepted, "rejected": self.rejected})

    def _reader(self) -> None:
        """Blocking reads from the parent (a thread); hands each message to the loop."""
        loop, stop = self._loop, self._stop
        assert loop is not None and stop is not None
        try:
            while True:
                msg = self.conn.recv()
                if msg.get("kind") == "close":
                    break
                loop.call_soon_threadsafe(self._from_parent, msg)
        except (EOFError, OSError):
            pass
        loop.call_soon_threadsafe(stop.set)

    def _from_parent(self, msg: dict[str, Any]) -> None:
        kind = msg.get("kind")
        if kind == "tick":
            self.hub.ingest(msg)
            self._frames.clear()
            for c in self.clients:
                c.wake.set()
        elif kind == "reply":
            fut = self._pending.pop(int(msg["id"]), None)
            if fut is not None and not fut.done():
                fut.set_result(msg)

    async def _ask_parent(self, req: Any) -> dict[str, Any]:
        assert self._loop is not None
        self._next_id += 1
        rid = self._next_id
        fut: asyncio.Future[dict[str, Any]] = self._loop.create_future()
        self._pending[rid] = fut
        self._to_parent({"kind": "request", "id": rid, "request": req})
        try:
            return await asyncio.wait_for(fut, REQUEST_TIMEOUT)
        finally:
            self._pending.pop(rid, None)

    # ---- serving
    async def main(self) -> None:
        """Serve until the parent says close or goes away."""
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        ws_log = logging.getLogger("armcosim.monitor.websockets")
        async with serve(self._handler, self.host, self.port,
                         process_request=self._process_request, compression=None,
                         max_size=64 * 1024, max_queue=16, write_limit=256 * 1024,
                         ping_interval=10, ping_timeout=20, close_timeout=2, open_timeout=5,
                         server_header="armcosim-monitor", logger=ws_log) as server:
            self.port = int(next(iter(server.sockets)).getsockname()[1])
            hosts = {self.host, "localhost", "127.0.0.1"} if is_loopback(self.host) \
                else {self.host}
            self._allowed_hosts = {f"[{h}]:{self.port}" if ":" in h else f"{h}:{self.port}"
                                   for h in hosts}
            if is_loopback(self.host):
                self._allowed_hosts.add(f"[::1]:{self.port}")
            self._to_parent({"kind": "ready", "port": self.port})
            threading.Thread(target=self._reader, name="monitor-parent", daemon=True).start()
            await self._stop.wait()
            for c in list(self.clients):
                await c.ws.close(1001, "monitor closing")

    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        host = request.headers.get("Host", "")
        if not (self.any_host or host in self._allowed_hosts):
            return connection.respond(403, "unknown Host header\n")
        if getattr(request, "method", "GET") != "GET":
            return connection.respond(405, "the monitor answers GET only\n")
        path = urlsplit(request.path).path
        if path == "/ws":
            origin = request.headers.get("Origin")
            if origin is not None and not self.any_host and \
                    urlsplit(origin).netloc not in self._allowed_hosts:
                return connection.respond(403, "foreign Origin: this monitor serves its own "
                                               "page only\n")
            return None  # the WebSocket handshake goes on
        if path == "/api/status":
            return self._response(_json(self.hub.status or {"state": "starting"}).encode(),
                                  "application/json; charset=utf-8", host)
        asset = self.assets.get(path)
        if asset is None:
            return connection.respond(404, "not found\n")
        return self._response(asset[0], asset[1], host)

    def _response(self, body: bytes, ctype: str, host: str) -> Response:
        csp = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
               f"connect-src 'self' ws://{host}; base-uri 'none'; form-action 'none'; "
               "frame-ancestors 'none'")
        headers = Headers([
            ("Content-Type", ctype), ("Content-Length", str(len(body))),
            ("Cache-Control", "no-store"), ("Connection", "close"),
            ("X-Content-Type-Options", "nosniff"), ("Referrer-Policy", "no-referrer"),
            ("Content-Security-Policy", csp), ("X-Frame-Options", "DENY"),
        ])
        return Response(200, "OK", headers, body)

    async def _handler(self, ws: ServerConnection) -> None:
        request = ws.request
        assert request is not None  # set once the handshake is done
        given = parse_qs(urlsplit(request.path).query).get("token", [""])[0]
        client = _Client(ws, control=secrets.compare_digest(given.encode(), self.token.encode()))
        self.clients.add(client)
        self._stats()
        sender: asyncio.Task[None] | None = None
        try:
            await client.send(_json(self.hello | {"control": client.control}))
            client.wake.set()
            sender = asyncio.create_task(self._send_frames(client))
            async for message in ws:
                reply = await self._handle(message)
                await client.send(_json(reply))
        except ConnectionClosed:
            pass
        finally:
            self.clients.discard(client)
            self._stats()
            if sender is not None:
                sender.cancel()
                with contextlib.suppress(asyncio.CancelledError, ConnectionClosed):
                    await sender

    def _frame(self, cursor: Cursor) -> bytes | None:
        """The next data frame (:mod:`.frames`) for a tab at ``cursor`` (advanced); encoded
        once per update for all tabs that have seen the same (the usual case: every tab is
        up to date)."""
        key = dataclasses.astuple(cursor)
        hit = self._frames.get(key)
        if hit is None:
            hit = (self.hub.frame_for(cursor), dataclasses.astuple(cursor))
            self._frames[key] = hit
        else:
            for name, value in zip(CURSOR_FIELDS, hit[1], strict=True):
                setattr(cursor, name, value)
        return hit[0]

    async def _send_frames(self, client: _Client) -> None:
        while True:
            await client.wake.wait()
            client.wake.clear()
            frame = self._frame(client.cursor)
            if frame is not None:
                await client.send(frame)  # a binary message

    async def _handle(self, message: str | bytes) -> dict[str, Any]:
        """Check one client message; forward it to the loop's process if it is valid."""
        try:
            req = parse_request(message, self.token)
        except ProtocolError as err:
            self.rejected += 1
            self._stats()
            return {"type": "reply", "id": err.request_id, "ok": False, "error": str(err)}
        try:
            answer = await self._ask_parent(req)
        except (TimeoutError, OSError) as err:
            self.rejected += 1
            self._stats()
            return {"type": "reply", "id": req.id, "request": req.type, "ok": False,
                    "error": f"the run did not answer ({type(err).__name__})"}
        if answer.get("ok"):
            self.accepted += 1
        else:
            self.rejected += 1
        self._stats()
        return {"type": "reply", "id": req.id, "request": req.type, "ok": bool(answer["ok"]),
                **({"message": answer.get("message", "")} if answer.get("ok")
                   else {"error": answer.get("error", "")})}


def main(argv: list[str] | None = None) -> int:
    """``python -m armcosim.gateway.monitor.worker FD``: serve until the parent closes."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        sys.stderr.write("usage: python -m armcosim.gateway.monitor.worker FD "
                         "(started by armcosim monitor)\n")
        return 2
    logging.basicConfig(level=logging.WARNING, format="monitor: %(levelname)s %(message)s")
    # a Ctrl-C in the terminal reaches this process too: the parent ends it (it closes
    # the socket), so it must not print a KeyboardInterrupt traceback of its own
    from armcosim.gateway.interrupts import ignore_sigint

    ignore_sigint()
    conn = Connection(int(args[0]))
    try:
        init = conn.recv()
    except (EOFError, OSError):
        return 1
    with contextlib.suppress(OSError):  # lower than the control loop's process
        os.nice(5)
    try:
        worker = Worker(conn, init)
        asyncio.run(worker.main())
    except OSError as err:  # e.g. the port is taken
        with contextlib.suppress(OSError):
            conn.send({"kind": "error", "message": f"{type(err).__name__}: {err}"})
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
