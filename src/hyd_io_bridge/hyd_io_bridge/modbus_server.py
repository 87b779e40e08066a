"""A Modbus TCP server with the I/O module's register map, in an asyncio thread of its own
(pymodbus). No rclpy import.

What the server holds is its owner's: on every access (any function code) `access` is called
with the output block as the access leaves it if the access writes the output register at
`rmap.output_address` (None otherwise) and returns the input image, which the access -- a read,
or the read half of a function-23 transaction -- then sees. The virtual rig serves its plant this
way; the tests serve fixed images.
"""
from __future__ import annotations

import asyncio
import threading
from typing import Callable, Optional

from .register_map import INPUTS, OUTPUTS, RegisterMap

Access = Callable[[Optional[list[int]]], list[int]]
"""outputs written (the whole output block) or None -> the input image (len(INPUTS) registers)."""

INSTALL_HINT = "pip install -r config/requirements.txt"


class RegisterServer:
    """Serves `rmap`'s input and output blocks on host:port (see module docstring). A server that
    cannot run (port taken, pymodbus missing) or stops unasked calls `on_end(reason)` from its
    thread; `close()` stops it without that call."""

    def __init__(self, rmap: RegisterMap, host: str, port: int, device_id: int,
                 access: Access, on_end: Callable[[str], None]):
        self.rmap, self.host, self.port, self.device_id = rmap, host, port, device_id
        self._access, self._on_end = access, on_end
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._closing = False
        self._thread = threading.Thread(target=self._serve, name="modbus-server", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            from pymodbus.server import StartAsyncTcpServer
            from pymodbus.simulator import DataType, SimData, SimDevice
        except ImportError as exc:
            self._end(f"pymodbus is not installed ({exc}): {INSTALL_HINT}")
            return
        rmap = self.rmap
        size = max(rmap.input_address + len(INPUTS), rmap.output_address + len(OUTPUTS))
        device = SimDevice(id=self.device_id,
                           simdata=[SimData(0, values=[0] * size, datatype=DataType.REGISTERS)],
                           action=self._action)
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(StartAsyncTcpServer(
                context=device, address=(self.host, self.port)))
        except BaseException as exc:  # noqa: BLE001 -- reported through on_end
            self._end(f"Modbus server failed: {exc!r}")
            return
        self._end("Modbus server stopped")  # without being asked (unless closing)

    def _end(self, reason: str) -> None:
        if not self._closing:
            self._on_end(reason)

    async def _action(self, func_code, start_address, address, count, registers, values):
        """pymodbus calls this on every access; `registers` is the device's image from
        `start_address` on, `values` what this access writes at `address` (None: a read)."""
        ia, oa = self.rmap.input_address, self.rmap.output_address
        written = None
        if values is not None and address <= oa < address + count:
            block = list(registers[oa - start_address:oa - start_address + len(OUTPUTS)])
            block[oa - address:oa - address + len(values)] = list(values)[:len(OUTPUTS)]
            written = block[:len(OUTPUTS)]
        registers[ia - start_address:ia - start_address + len(INPUTS)] = self._access(written)
        return None

    def close(self) -> None:
        """Stop serving (an asked-for stop: no on_end call); again: nothing."""
        if self._closing:
            return
        self._closing = True
        if self._loop is None:
            return
        from pymodbus.server import ServerAsyncStop
        try:
            asyncio.run_coroutine_threadsafe(ServerAsyncStop(), self._loop).result(timeout=2.0)
        except Exception:  # noqa: BLE001 -- stopping anyway (the server may never have started)
            return
        self._thread.join(timeout=2.0)
