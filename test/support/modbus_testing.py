"""Helpers of the ROS-free Modbus tests (test_modbus_link.py, test_io_cycle.py): a real Modbus
TCP server on loopback (hyd_io_bridge.modbus_server, the virtual rig's) serving an image the test
sets, and a BridgeSink that records what the I/O cycle publishes, requests and logs."""
from __future__ import annotations

import itertools
import threading
import time
from typing import Callable, Optional

from hyd_io_bridge.bridge_params import default_register_map
from hyd_io_bridge.modbus_link import LinkConfig, ModbusLink
from hyd_io_bridge.modbus_server import RegisterServer

from support.isolation import DOMAIN_ID

RMAP = default_register_map()
_ports = itertools.count(20000 + DOMAIN_ID * 20)   # ports of this test session's own


def free_port() -> int:
    """A loopback port of this test session's own, not used before in it."""
    return next(_ports)


def config(port: int, timeout_s: float = 0.5, reconnect_min_s: float = 0.05,
           reconnect_max_s: float = 0.4) -> LinkConfig:
    return LinkConfig("127.0.0.1", port, 1, timeout_s, reconnect_min_s, reconnect_max_s)


class ImageServer:
    """A RegisterServer whose input image is `inputs` (the step counter counts the accesses if
    `count_steps`), or what `access` returns; it keeps the output blocks written."""

    def __init__(self, inputs: Optional[list[int]] = None, count_steps: bool = True,
                 access: Optional[Callable[[Optional[list[int]]], list[int]]] = None,
                 port: Optional[int] = None):
        self.port = port if port is not None else free_port()
        self.inputs = inputs if inputs is not None else RMAP.encode_inputs(
            0, 0.3734, 52e5, 50e5, 2e5, 0.004, False, False)
        self.count_steps, self.step = count_steps, 0
        self.written: list[list[int]] = []
        self.ended: list[str] = []
        self.lock = threading.Lock()
        self.server = RegisterServer(RMAP, "127.0.0.1", self.port, 1, access or self._access,
                                     self.ended.append)
        self.wait_listening()

    def _access(self, outputs: Optional[list[int]]) -> list[int]:
        with self.lock:
            if outputs is not None:
                self.written.append(outputs)
            if self.count_steps:
                self.step += 1
            image = list(self.inputs)
            image[0], image[1] = self.step >> 16 & 0xFFFF, self.step & 0xFFFF
            return image

    def set_inputs(self, image: list[int]) -> None:
        with self.lock:
            self.inputs = list(image)

    def wait_listening(self, timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            link = ModbusLink(config(self.port), RMAP)
            try:
                if link.connect():
                    return
            finally:
                link.close()
            assert not self.ended, self.ended
            time.sleep(0.05)
        raise AssertionError(f"no Modbus server listening on port {self.port}")

    def close(self) -> None:
        self.server.close()


class RecordingSink:
    """The BridgeSink of a test: what the cycle publishes, requests and logs, in order."""

    def __init__(self):
        self.samples: list = []
        self.stops: list[str] = []
        self.lines: list[tuple[str, str]] = []
        self.clock_ns: Optional[int] = None   # None: the system clock

    def publish_sample(self, sample) -> None:
        self.samples.append(sample)

    def request_all_stop(self, reason: str) -> None:
        self.stops.append(reason)

    def log(self, level: str, text: str) -> None:
        self.lines.append((level, text))

    def now_ns(self) -> int:
        return time.time_ns() if self.clock_ns is None else self.clock_ns

    def said(self, words: str) -> int:
        return sum(words in text for _, text in self.lines)


def wait_for(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.005)
    assert condition(), f"timed out after {timeout_s:g} s waiting for {what}"
