"""The desk's web server: the page, its assets, a websocket per page, CSV of the plot window.
aiohttp on an asyncio loop in a thread of its own; no rclpy import (the node hands it a `Hub`).

Routes: `/` the page, `/static/*` its script and style and, in `static/vendor/`, the plotting
library uPlot (installed with the package: nothing is fetched at run time), `/ws` the live
connection, `/window.csv` the plot window at full rate.
Where a token is required (access.py) every route but the static assets checks it: the query's
`token=` (the link an operator is handed) or the cookie the page then holds.
"""
from __future__ import annotations

import asyncio
import itertools
import json
import threading
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable, Optional, Protocol

from aiohttp import WSMsgType, web

from . import access
from .requests import RequestError, parse

STATIC = Path(str(resources.files(__package__) / "static"))
TOKEN_COOKIE = "hyd_desk_token"
HEARTBEAT_S = 5.0
"""A ping to every page this often [s]; no pong within half of it closes the connection."""
JOG_FRAME_PERIOD_S = 0.25
"""Plot frames go to every page at most this often [s] while a page holds the jog: the jog's
repeats run on the page's main thread, which also draws the plots, and they must come within
the dead-man's hold timeout (0.12 s). Drawing at its full rate, a headless page beside the 1 kHz
loop on two cores repeated its 50 ms jog 13-474 ms apart (the desk let go of the jog after
0.13 s); not drawing, 20-110 ms."""


VENDOR_FILES = ("uPlot.iife.min.js", "uPlot.min.css")


def missing_assets() -> str:
    """'' if the page's files are installed, else which are not and how to get them."""
    gone = [n for n in ("index.html", "desk.js", "desk.css") if not (STATIC / n).is_file()]
    gone += [f"vendor/{n}" for n in VENDOR_FILES if not (STATIC / "vendor" / n).is_file()]
    if not gone:
        return ""
    return (f"the desk's page files {', '.join(gone)} are not installed in {STATIC}: run `npm ci` "
            "in src/hyd_io_bridge before colcon build (test/setup_env.sh does both)")


class Hub(Protocol):
    """What the server needs of the node (called on the server's thread)."""

    def connected(self, page: str) -> list[dict]: ...          # first messages for a new page
    def request(self, page: str, req) -> None: ...             # a checked request
    def disconnected(self, page: str) -> None: ...
    def frame(self, window_s: float) -> dict: ...              # plot data of one window
    def jogging(self) -> bool: ...                             # a page holds the jog
    def window_csv(self, window_s: float) -> str: ...


@dataclass
class Page:
    """One open page: its websocket, its outbox, the plot window it shows, whether a frame is on its
    way (sent and not yet acknowledged by the page).

    Everything to a page goes through its outbox, written by one task in the order it was queued.
    A page's first messages (the desk's state as of its connection) are queued before anything
    else can be: sent directly, with an `await` between the snapshot and its send, a state change
    broadcast in that gap reached the page first and the older snapshot after it -- a fresh page
    showed ALL-STOP LATCHED with the selector in mode 1, until the next change."""

    ws: web.WebSocketResponse
    outbox: "asyncio.Queue[str]" = field(default_factory=asyncio.Queue)
    window_s: float = 10.0
    sending: bool = False
    owed: bool = False        # a frame tick came while `sending`: the frame goes at the ack


class DeskServer:
    """Serves the desk on host:port from its own thread (start/stop)."""

    def __init__(self, hub: Hub, host: str, port: int, token: str, frame_rate_hz: float,
                 log: Callable[[str], None] = print):
        self.hub, self.host, self.port, self.token = hub, host, port, token
        self.frame_period = 1.0 / frame_rate_hz
        self.log = log
        self.pages: dict[str, Page] = {}
        self._ids = itertools.count(1)
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._thread: Optional[threading.Thread] = None
        self._runner: Optional[web.AppRunner] = None
        self._frame_task: Optional[asyncio.Task] = None
        self._ready = threading.Event()
        self._error: Optional[BaseException] = None
        self.url = ""

    # ------------------------------------------------------------------ life cycle
    def start(self, timeout: float = 10.0) -> str:
        """Bind and serve; the page's URL. OSError (e.g. the port is taken) if it cannot bind."""
        self._thread = threading.Thread(target=self._run, name="desk-web", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise TimeoutError("the desk's web server did not start")
        if self._error is not None:
            raise self._error
        return self.url

    def stop(self) -> None:
        loop = self._loop
        if loop is None:
            return
        fut = asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        try:
            fut.result(5.0)
        except Exception:  # noqa: BLE001 -- stopping anyway
            pass
        loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 -- handed to start()
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._frame_task = loop.create_task(self._frames())
        loop.run_forever()
        loop.close()

    async def _serve(self) -> None:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/window.csv", self._csv)
        app.router.add_static("/static/", STATIC, follow_symlinks=False)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        port = self._runner.addresses[0][1]
        self.port = port
        self.url = f"http://{self.host}:{port}/"

    async def _shutdown(self) -> None:
        if self._frame_task is not None:
            self._frame_task.cancel()
        for page in list(self.pages.values()):
            await page.ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    # ------------------------------------------------------------------ access
    def _authorised(self, request: web.Request) -> bool:
        if not access.token_required(self.host):
            return True
        given = request.query.get("token") or request.cookies.get(TOKEN_COOKIE, "")
        return access.token_ok(given, self.token)

    def _refuse(self) -> web.Response:
        return web.Response(status=403, text="this desk needs its token: open the link with "
                                             "?token=... that came with it")

    async def _index(self, request: web.Request) -> web.StreamResponse:
        if not self._authorised(request):
            return self._refuse()
        resp = web.FileResponse(STATIC / "index.html")
        if access.token_required(self.host):
            resp.set_cookie(TOKEN_COOKIE, request.query.get("token", ""), httponly=True,
                            samesite="Strict")
        return resp

    async def _csv(self, request: web.Request) -> web.Response:
        if not self._authorised(request):
            return self._refuse()
        try:
            window = float(request.query.get("window", "10"))
        except ValueError:
            return web.Response(status=400, text="window must be a number of seconds")
        text = self.hub.window_csv(window)
        return web.Response(text=text, content_type="text/csv", headers={
            "Content-Disposition": f'attachment; filename="hyd_desk_window_{int(time.time())}.csv"'})

    # ------------------------------------------------------------------ pages
    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if not self._authorised(request):
            return self._refuse()
        # A page that dies closes its connection at once (the kernel does); one that hangs is
        # dropped after a missed pong. Not sooner: a page busy drawing answers a ping late, and
        # the 1 s heartbeat tried first (pong within 0.5 s) cut live pages -- their clicks were
        # lost while they reconnected. The jog's dead-man does not wait for this (dead_man.py).
        # Uncompressed: the browser offers permessage-deflate, and aiohttp then deflates every
        # frame of over 4 kB in a thread pool -- CPU on both ends for bytes that stay on this
        # machine (a frame is ~60 kB; 1.2 MB/s at 20 frames/s is nothing to a LAN either).
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT_S, compress=False)
        await ws.prepare(request)
        page_id = f"page{next(self._ids)}"
        page = self.pages[page_id] = Page(ws)
        for msg in self.hub.connected(page_id):      # no await from registration to here
            page.outbox.put_nowait(json.dumps(msg))
        writer = asyncio.get_running_loop().create_task(self._write(page))
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    req = parse(msg.data)
                except RequestError as exc:
                    await ws.send_str(json.dumps({"type": "reply", "op": "?", "ok": False,
                                                  "message": str(exc)}))
                    continue
                if req.op == "window":
                    page.window_s = min(60.0, max(5.0, req["s"]))
                    continue
                if req.op == "frame_ack":
                    page.sending = False
                    if page.owed:      # its tick passed while the last frame was on its way
                        page.owed = False
                        self._send_frame(page, {})
                    continue
                self.hub.request(page_id, req)
        finally:
            self.pages.pop(page_id, None)
            writer.cancel()
            self.hub.disconnected(page_id)
        return ws

    async def _write(self, page: Page) -> None:
        """Send a page's outbox in order until its connection closes."""
        while True:
            text = await page.outbox.get()
            if page.ws.closed:
                return
            try:
                await page.ws.send_str(text)
            except ConnectionError:
                return

    def send(self, page_id: str, msg: dict) -> None:
        """Queue `msg` to one page (any thread)."""
        self._post(self._enqueue, page_id, json.dumps(msg))

    def broadcast(self, msg: dict) -> None:
        """Queue `msg` to every page (any thread)."""
        self._post(self._enqueue_all, json.dumps(msg))

    def _post(self, fn, *args) -> None:
        """Run fn(*args) on the server's loop, in the order of the calls."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:
            pass     # the loop is stopping

    def _enqueue(self, page_id: str, text: str) -> None:
        page = self.pages.get(page_id)
        if page is not None and not page.ws.closed:
            page.outbox.put_nowait(text)

    def _enqueue_all(self, text: str) -> None:
        for page_id in list(self.pages):
            self._enqueue(page_id, text)

    async def _frames(self) -> None:
        """Plot frames at the frame rate to every page, one window computed once for all pages
        that show it; a page that has not acknowledged its last frame skips this one (no queue
        grows: a slow page gets fewer frames, never old ones)."""
        next_at = time.monotonic()
        while True:
            next_at += JOG_FRAME_PERIOD_S if self.hub.jogging() else self.frame_period
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            if time.monotonic() - next_at > 1.0:
                next_at = time.monotonic()     # far behind (machine stalled): do not catch up
            if not self.pages:
                continue
            texts: dict[float, str] = {}
            for page in list(self.pages.values()):
                if page.sending:   # sent at its ack instead (an ack just after its tick
                    # had the page draw two frames of three, 13-18 frames/s at 20/s)
                    page.owed = True
                elif not page.ws.closed:
                    self._send_frame(page, texts)

    def _send_frame(self, page: Page, texts: dict[float, str]) -> None:
        """The newest frame of `page`'s window to it; `texts`: frames built in this tick, by
        window (one window computed once for all pages that show it)."""
        if page.window_s not in texts:
            frame = self.hub.frame(page.window_s)
            frame["type"] = "frame"
            texts[page.window_s] = json.dumps(frame)
        # `sending` stays set until the page acknowledges the frame (frame_ack): one frame in
        # flight per page. Without it a page that drew slower than the frames came let them
        # pile up in the socket (MBs on loopback) and every state and reply waited behind
        # them -- seconds, seen with two headless pages.
        page.sending = True
        page.outbox.put_nowait(texts[page.window_s])
