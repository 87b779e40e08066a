"""A Modbus TCP server with the I/O module's register map (modbus_tcp.TcpServer, threads of its
own). No rclpy import.

What the server holds is its owner's: on every access (any function code) `access` is called
with the output block as the access leaves it if the access writes into the output block at
`rmap.output_address` (None otherwise) and returns the input image, which the access -- a read,
or the read half of a function-23 transaction -- then sees. The virtual rig serves its plant this
way; the tests serve fixed images.
"""
from __future__ import annotations

import struct
import threading
from typing import Callable, Optional

from .modbus_tcp import (ILLEGAL_ADDRESS, ILLEGAL_FUNCTION, ILLEGAL_VALUE, READ_MAX,
                         RW_WRITE_MAX, WRITE_MAX, ModbusException, TcpServer, bytes_registers,
                         registers_bytes)
from .register_map import INPUTS, OUTPUTS, RegisterMap

Access = Callable[[Optional[list[int]]], list[int]]
"""outputs written (the whole output block) or None -> the input image (len(INPUTS) registers)."""


class RegisterServer:
    """Serves `rmap`'s input and output blocks on host:port (see module docstring). A server that
    cannot run (port taken) or stops unasked calls `on_end(reason)` from its thread; `close()`
    stops it without that call."""

    def __init__(self, rmap: RegisterMap, host: str, port: int, device_id: int,
                 access: Access, on_end: Callable[[str], None]):
        self.rmap, self.host, self.port, self.device_id = rmap, host, port, device_id
        self._access = access
        self.size = max(rmap.input_address + len(INPUTS), rmap.output_address + len(OUTPUTS))
        self.registers = [0] * self.size
        self._lock = threading.Lock()   # one access at a time, whatever the connections
        self._server = TcpServer(host, port, device_id, self._respond, on_end)

    # ------------------------------------------------------------------ the function codes
    def _respond(self, pdu: bytes) -> bytes:
        fc = pdu[0]
        try:
            if fc in (3, 4):
                address, count = struct.unpack_from(">HH", pdu, 1)
                return self._read_answer(fc, None, address, count)
            if fc == 6:
                address, value = struct.unpack_from(">HH", pdu, 1)
                self._access_with((address, [value]), None)
                return pdu[:5]
            if fc == 16:
                address, count, nbytes = struct.unpack_from(">HHB", pdu, 1)
                values = self._values(pdu[6:], count, nbytes, WRITE_MAX)
                self._access_with((address, values), None)
                return pdu[:5]
            if fc == 23:
                ra, rc, wa, wc, nbytes = struct.unpack_from(">HHHHB", pdu, 1)
                return self._read_answer(fc, (wa, self._values(pdu[10:], wc, nbytes, RW_WRITE_MAX)),
                                         ra, rc)
        except struct.error:
            raise ModbusException(ILLEGAL_VALUE, "a truncated request") from None
        raise ModbusException(ILLEGAL_FUNCTION)

    @staticmethod
    def _values(data: bytes, count: int, nbytes: int, most: int) -> list[int]:
        if not 1 <= count <= most or nbytes != 2 * count or len(data) != nbytes:
            raise ModbusException(ILLEGAL_VALUE)
        return bytes_registers(data)

    def _read_answer(self, fc: int, write: Optional[tuple[int, list[int]]],
                     address: int, count: int) -> bytes:
        if not 1 <= count <= READ_MAX:
            raise ModbusException(ILLEGAL_VALUE)
        regs = self._access_with(write, (address, count))
        return bytes((fc, 2 * count)) + registers_bytes(regs)

    def _access_with(self, write: Optional[tuple[int, list[int]]],
                     read: Optional[tuple[int, int]]) -> list[int]:
        """One access: the write (address, values) applied, the owner's `access` called, the
        read (address, count) answered from the image as it then is."""
        for address, n in ([(write[0], len(write[1]))] if write else []) + ([read] if read else []):
            if address + n > self.size:
                raise ModbusException(ILLEGAL_ADDRESS)
        ia, oa = self.rmap.input_address, self.rmap.output_address
        with self._lock:
            written = None
            if write is not None:
                address, values = write
                self.registers[address:address + len(values)] = values
                if address < oa + len(OUTPUTS) and oa < address + len(values):
                    written = self.registers[oa:oa + len(OUTPUTS)]
            self.registers[ia:ia + len(INPUTS)] = self._access(written)
            if read is None:
                return []
            address, count = read
            return self.registers[address:address + count]

    def close(self) -> None:
        """Stop serving (an asked-for stop: no on_end call); again: nothing."""
        self._server.close()
