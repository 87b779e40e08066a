"""The I/O bridge's Modbus TCP link to the rig's I/O module. No rclpy import.

- `ModbusLink`: one connection (modbus_tcp.TcpClient, no retries of its own). Per period one
  function-23 transaction writes the output block and reads the input block, or -- while there
  are no outputs to write -- a read of the input block; either way the inputs come back converted
  to SI by register_map.py. A failed transaction raises ConnectionError (modbus_tcp's
  ModbusLinkError, its text saying what failed) or OSError.
- `Backoff`: the reconnect delay, doubling from its minimum to its maximum, back to the minimum
  once connected.
- `run_with_reconnect`: connect, run a session on the connection until it fails, close, wait,
  connect again -- until asked to stop.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Optional

from .modbus_tcp import TcpClient
from .register_map import INPUTS, RawInputs, RegisterMap


@dataclass(frozen=True)
class LinkConfig:
    """Where the I/O module is and how long to wait for it (io.modbus.*, reconnect.*)."""

    host: str
    port: int
    device_id: int
    timeout_s: float
    """A transaction not answered within this [s] counts as lost."""
    reconnect_min_s: float
    reconnect_max_s: float


class ModbusLink:
    """One Modbus TCP connection to the I/O module (see module docstring)."""

    def __init__(self, config: LinkConfig, rmap: RegisterMap):
        self.client = TcpClient(config.host, config.port, config.device_id, config.timeout_s)
        self.rmap = rmap

    def connect(self) -> bool:
        return self.client.connect()

    def close(self) -> None:
        self.client.close()

    def transact(self, outputs: Optional[list[int]]) -> RawInputs:
        """Write `outputs` (the output block) and read the inputs in one transaction, or only
        read them (`outputs` None); the inputs in SI."""
        regs = self._read() if outputs is None else self._exchange(outputs)
        return self.rmap.decode_inputs(regs)

    def _read(self) -> list[int]:
        return self.client.read_holding(self.rmap.input_address, len(INPUTS))

    def _exchange(self, outputs: list[int]) -> list[int]:
        return self.client.read_write(self.rmap.input_address, len(INPUTS),
                                      self.rmap.output_address, outputs)


class Backoff:
    """Reconnect delay [s]: `min_s` first, doubled after every failed attempt up to `max_s`.
    The limits may change between attempts (the reconnect.* parameters are not read-only)."""

    def __init__(self, min_s: float, max_s: float):
        self.min_s, self.max_s = min_s, max_s
        self.delay_s = min_s

    def reset(self) -> None:
        """Connected: the next loss waits the minimum again."""
        self.delay_s = self.min_s

    def grow(self) -> None:
        """Another attempt failed: wait twice as long next time (at most max_s)."""
        self.delay_s = min(self.delay_s * 2.0, self.max_s)


def run_with_reconnect(config: Callable[[], LinkConfig], rmap: RegisterMap, stop: threading.Event,
                       session: Callable[[ModbusLink], None],
                       on_connect: Callable[[], None], on_lost: Callable[[str], None],
                       on_retry: Callable[[], None] = lambda: None) -> None:
    """Until `stop` is set: connect (with `config()` as it is now), call `on_connect()`, run
    `session(link)` until it raises, report why on `on_lost(why)`, close, wait the Backoff's
    delay (`on_retry()` after it) and connect again. A failed connect counts as a loss too; so
    does any other exception of the session, never a dead thread."""
    first = config()
    backoff = Backoff(first.reconnect_min_s, first.reconnect_max_s)
    while not stop.is_set():
        cfg = config()
        backoff.min_s, backoff.max_s = cfg.reconnect_min_s, cfg.reconnect_max_s
        link = ModbusLink(cfg, rmap)
        try:
            if not link.connect():
                raise ConnectionError("cannot connect")
            on_connect()
            backoff.reset()
            session(link)
        except (ConnectionError, OSError) as exc:
            on_lost(str(exc))
        except Exception as exc:  # noqa: BLE001 -- the I/O thread must outlive any failure
            on_lost(f"{type(exc).__name__}: {exc}")
        finally:
            link.close()
        if stop.wait(backoff.delay_s):
            break
        on_retry()
        backoff.grow()
