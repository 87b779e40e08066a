"""Modbus TCP on plain sockets: the framing (MBAP header + PDU), a blocking client and a
thread-per-connection server. No rclpy import, no pymodbus.

Function codes: 3 (read holding registers), 4 (read input registers, served from the same
image), 6 (write single register), 16 (write multiple registers), 23 (read/write multiple
registers: the write first, then the read, in one transaction) -- what the I/O module's register
map needs (modbus_link.py, modbus_server.py). Anything else is answered with exception 1
(illegal function), an address outside the image with 2, a count outside the standard's limits
with 3.

Why not pymodbus (3.16, still the reference the tests hold both ends against:
test_modbus_interop.py): on loopback here a function-23 transaction cost pymodbus's client
~140 µs and its asyncio server ~300 µs of CPU, so at 1 kHz the virtual rig and the I/O bridge
took 80-95 % of the core they share at SCHED_FIFO, and with a busy neighbour that core's loop
stalled past the selector's sample timeout. This module's client and server: the README's
"Modbus path" figures (bench_modbus.py).
"""
from __future__ import annotations

import socket
import struct
import threading
import time
from typing import Callable, Optional

HEADER = struct.Struct(">HHHB")   # transaction id, protocol id (0), length (unit id + PDU), unit id
MAX_PDU = 253                     # bytes (Modbus application protocol v1.1b3, 4.1)
READ_MAX, WRITE_MAX, RW_WRITE_MAX = 125, 123, 121   # registers per request (FC 3/4, 16, 23)

ILLEGAL_FUNCTION, ILLEGAL_ADDRESS, ILLEGAL_VALUE, DEVICE_FAILURE = 1, 2, 3, 4
EXCEPTION_NAMES = {ILLEGAL_FUNCTION: "illegal function", ILLEGAL_ADDRESS: "illegal data address",
                   ILLEGAL_VALUE: "illegal data value", DEVICE_FAILURE: "server device failure",
                   11: "gateway target device failed to respond"}


class ModbusException(Exception):
    """A request the server answers with exception `code` (the PDU's exception code)."""

    def __init__(self, code: int, text: str = ""):
        super().__init__(text or EXCEPTION_NAMES.get(code, f"exception {code}"))
        self.code = code


class ModbusLinkError(ConnectionError):
    """A transaction that failed: no answer in time, a closed connection, a malformed or
    mismatched answer, or an exception answer (the text says which)."""


def registers_bytes(values: list[int]) -> bytes:
    """16-bit registers as big-endian bytes (each value 0..65535)."""
    return struct.pack(f">{len(values)}H", *values)


def bytes_registers(data: bytes) -> list[int]:
    return list(struct.unpack(f">{len(data) // 2}H", data))


# ------------------------------------------------------------------ the client
class TcpClient:
    """One Modbus TCP connection to `host:port`, unit `device_id`; every transaction must be
    answered within `timeout_s` [s] or raises ModbusLinkError (the connection is then unusable:
    close it and connect again, an answer arriving late would be taken for the next one's)."""

    def __init__(self, host: str, port: int, device_id: int, timeout_s: float):
        self.host, self.port, self.device_id, self.timeout_s = host, port, device_id, timeout_s
        self.sock: Optional[socket.socket] = None
        self._tid = 0
        self._buf = bytearray(HEADER.size + MAX_PDU)

    def connect(self) -> bool:
        """Open the connection; False (and closed) if it cannot be opened."""
        self.close()
        try:
            self.sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
            # one small request and its answer per period: never held back to fill a segment
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            self.close()
            return False
        return True

    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            finally:
                self.sock = None

    def read_holding(self, address: int, count: int) -> list[int]:
        """Function 3: `count` registers from `address`."""
        return self._read_answer(self.request(struct.pack(">BHH", 3, address, count)), count)

    def write_registers(self, address: int, values: list[int]) -> None:
        """Function 16: `values` from `address`."""
        answer = self.request(struct.pack(">BHHB", 16, address, len(values), 2 * len(values))
                              + registers_bytes(values))
        if answer[1:5] != struct.pack(">HH", address, len(values)):
            raise ModbusLinkError(f"function 16: the answer confirms {answer[1:5].hex()}, "
                                  f"not address {address} count {len(values)}")

    def read_write(self, read_address: int, read_count: int, write_address: int,
                   values: list[int]) -> list[int]:
        """Function 23: write `values` at `write_address`, then read `read_count` registers from
        `read_address`, in one transaction."""
        pdu = struct.pack(">BHHHHB", 23, read_address, read_count, write_address, len(values),
                          2 * len(values)) + registers_bytes(values)
        return self._read_answer(self.request(pdu), read_count)

    @staticmethod
    def _read_answer(answer: bytes, count: int) -> list[int]:
        if len(answer) != 2 + 2 * count or answer[1] != 2 * count:
            raise ModbusLinkError(f"function {answer[0]}: {len(answer) - 2} bytes of registers "
                                  f"in the answer, {2 * count} asked for")
        return bytes_registers(answer[2:])

    def request(self, pdu: bytes) -> bytes:
        """Send one request PDU, return the answer's PDU (exception answers raised)."""
        if self.sock is None:
            raise ModbusLinkError("not connected")
        self._tid = (self._tid + 1) & 0xFFFF
        sent = time.monotonic()
        deadline = sent + self.timeout_s
        try:
            self.sock.settimeout(self.timeout_s)
            self.sock.sendall(HEADER.pack(self._tid, 0, len(pdu) + 1, self.device_id) + pdu)
            tid, proto, length, unit = HEADER.unpack(self._recv(HEADER.size, deadline))
            if not 2 <= length <= MAX_PDU + 1:
                raise ModbusLinkError(f"an answer of length {length}")
            answer = self._recv(length - 1, deadline)
        except socket.timeout:
            raise ModbusLinkError(f"no answer within {self.timeout_s * 1e3:.0f} ms (given up "
                                  f"{(time.monotonic() - sent) * 1e3:.0f} ms after the request)"
                                  ) from None
        if (tid, proto, unit) != (self._tid, 0, self.device_id):
            raise ModbusLinkError(f"an answer for transaction {tid} (protocol {proto}, unit "
                                  f"{unit}) to transaction {self._tid} (unit {self.device_id})")
        if answer[0] == pdu[0] | 0x80:
            code = answer[1] if len(answer) > 1 else 0
            raise ModbusLinkError(f"function {pdu[0]}: the server answered exception {code} "
                                  f"({EXCEPTION_NAMES.get(code, 'unknown')})")
        if answer[0] != pdu[0]:
            raise ModbusLinkError(f"an answer of function {answer[0]} to function {pdu[0]}")
        return answer

    def _recv(self, n: int, deadline: float) -> bytes:
        view = memoryview(self._buf)[:n]
        got = 0
        while got < n:
            # past the deadline still what has arrived (a timeout of 0: no waiting) -- this
            # thread may have been the one held up, not the answer
            self.sock.settimeout(max(deadline - time.monotonic(), 0.0))
            try:
                k = self.sock.recv_into(view[got:])
            except BlockingIOError:
                raise socket.timeout() from None
            if k == 0:
                raise ModbusLinkError("the server closed the connection")
            got += k
        return bytes(view)


# ------------------------------------------------------------------ the server
Respond = Callable[[bytes], bytes]
"""A request PDU -> the answer PDU (raise ModbusException for an exception answer)."""


class TcpServer:
    """Serves Modbus TCP on host:port, one thread per connection (daemon threads created by the
    listening thread, so they inherit its scheduling): each request of unit `device_id` is
    answered with `respond(pdu)`; a request for another unit with exception 11. A server that
    cannot listen, or whose listening socket fails unasked, calls `on_end(reason)`; `close()`
    stops it without that call."""

    def __init__(self, host: str, port: int, device_id: int, respond: Respond,
                 on_end: Callable[[str], None]):
        self.host, self.port, self.device_id = host, port, device_id
        self._respond, self._on_end = respond, on_end
        self._closing = False
        self._listener: Optional[socket.socket] = None
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._listen, name="modbus-server", daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        try:
            self._listener = socket.create_server((self.host, self.port), reuse_port=False)
        except OSError as exc:
            self._end(f"Modbus server cannot listen on {self.host}:{self.port}: {exc}")
            return
        while not self._closing:
            try:
                conn, _ = self._listener.accept()
            except OSError as exc:
                self._end(f"Modbus server stopped: {exc}")
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                if self._closing:
                    conn.close()
                    return
                self._conns.add(conn)
            threading.Thread(target=self._serve, args=(conn,), name="modbus-conn",
                             daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        """One connection's requests until the client closes it (or sends garbage)."""
        try:
            reader = conn.makefile("rb", buffering=4096)
            while True:
                header = reader.read(HEADER.size)
                if len(header) < HEADER.size:
                    return
                tid, proto, length, unit = HEADER.unpack(header)
                if proto != 0 or not 2 <= length <= MAX_PDU + 1:
                    return  # not Modbus TCP: drop the connection
                pdu = reader.read(length - 1)
                if len(pdu) < length - 1:
                    return
                answer = self._answer(pdu, unit)
                conn.sendall(HEADER.pack(tid, 0, len(answer) + 1, unit) + answer)
        except OSError:
            return
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def _answer(self, pdu: bytes, unit: int) -> bytes:
        try:
            if unit != self.device_id:
                raise ModbusException(11)
            return self._respond(pdu)
        except ModbusException as exc:
            return bytes((pdu[0] | 0x80, exc.code))
        except Exception:  # noqa: BLE001 -- the device's own failure: answered, never a dead thread
            return bytes((pdu[0] | 0x80, DEVICE_FAILURE))

    def _end(self, reason: str) -> None:
        if not self._closing:
            self._on_end(reason)

    def close(self) -> None:
        """Stop listening and drop every connection (an asked-for stop: no on_end call)."""
        if self._closing:
            return
        self._closing = True
        with self._lock:
            conns, self._conns = list(self._conns), set()
        for s in ([self._listener] if self._listener else []) + conns:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()
        self._thread.join(timeout=2.0)
