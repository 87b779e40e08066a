"""pymodbus's Modbus TCP server -- the reference implementation the project's own Modbus code
(hyd_io_bridge.modbus_tcp) is held against -- in an asyncio thread of its own on loopback."""
from __future__ import annotations

import asyncio
import threading
from typing import Awaitable, Callable, Optional, Sequence

Action = Callable[..., Awaitable[None]]
"""pymodbus's simulator hook: (func_code, start_address, address, count, registers, values)."""


class ReferenceServer:
    """pymodbus's simulator device with registers `values` (address 0 on), unit 1, on
    127.0.0.1:`port`; `action` (if given) is called on every access and may change `registers`."""

    def __init__(self, port: int, values: Sequence[int], action: Optional[Action] = None):
        from pymodbus.server import StartAsyncTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice
        self.port = port
        device = SimDevice(id=1, simdata=[SimData(0, values=list(values), datatype=DataType.REGISTERS)],
                           action=action)
        self.loop = asyncio.new_event_loop()
        self.failed: list[BaseException] = []   # why the server could not run, for the test
        self._serving = StartAsyncTcpServer(context=device, address=("127.0.0.1", port))
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        try:
            self.loop.run_until_complete(self._serving)
        except BaseException as exc:  # noqa: BLE001 -- seen by the test through `failed`
            self.failed.append(exc)

    def close(self) -> None:
        from pymodbus.server import ServerAsyncStop
        asyncio.run_coroutine_threadsafe(ServerAsyncStop(), self.loop).result(timeout=2.0)
        self.thread.join(timeout=2.0)
