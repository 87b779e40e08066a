"""The desk's web server paces plot frames for each page (issue 14): one frame in flight until
the page acknowledges it, and a frame whose tick came while the last one was on its way goes at
the acknowledgement, not a tick later. The real DeskServer on loopback, a real websocket client
(aiohttp's); the hub -- the node's side, which the server only calls -- hands out numbered frames.
"""
import asyncio
import itertools
import json
import time

import aiohttp

from hyd_io_bridge.desk.web_server import DeskServer

PERIOD_S = 2.0     # long, so that "at the ack" and "at the next tick" are seconds apart


class NumberedFrames:
    """A hub whose every frame carries its number."""

    def __init__(self):
        self.count = itertools.count(1)

    def connected(self, page):
        return [{"type": "hello"}]

    def request(self, page, req):
        pass

    def disconnected(self, page):
        pass

    def frame(self, window_s):
        return {"n": next(self.count)}

    def jogging(self):
        return False

    def window_csv(self, window_s):
        return ""


async def _next_frame(ws, timeout: float):
    """(arrival time [monotonic s], frame) of the next frame within `timeout` s, or None."""
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0:
        try:
            msg = await ws.receive(timeout=left)
        except asyncio.TimeoutError:
            return None
        m = json.loads(msg.data)
        if m.get("type") == "frame":
            return time.monotonic(), m
    return None


async def _flow(url: str) -> dict:
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        got = {}
        got["first"] = await _next_frame(ws, 3 * PERIOD_S)
        # no ack: the next tick (one period after the first) passes and sends nothing; the ack
        # then comes 3/4 of a period before the tick after it
        got["unacked"] = await _next_frame(ws, 1.25 * PERIOD_S)
        acked_at = time.monotonic()
        await ws.send_str(json.dumps({"op": "frame_ack"}))
        got["at_ack"] = await _next_frame(ws, 0.5 * PERIOD_S)
        got["acked_at"] = acked_at
        return got


def test_one_frame_in_flight_and_an_owed_frame_goes_at_the_ack():
    server = DeskServer(NumberedFrames(), "127.0.0.1", 0, "", 1.0 / PERIOD_S, log=lambda s: None)
    url = server.start().rstrip("/") + "/ws"
    try:
        got = asyncio.run(_flow(url))
    finally:
        server.stop()
    assert got["first"] is not None, "no frame within three frame periods"
    assert got["unacked"] is None, f"a second frame before the first was acknowledged: {got}"
    # the ticks that passed meanwhile owe the page one frame, the newest, sent on the ack
    assert got["at_ack"] is not None, "no frame within half a period of the ack"
    assert got["at_ack"][1]["n"] == 2, got
