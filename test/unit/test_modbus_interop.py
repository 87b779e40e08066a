"""The project's own Modbus TCP (hyd_io_bridge.modbus_tcp: the bridge's client, the virtual
rig's server) held against the reference implementation, pymodbus, over loopback: pymodbus's
client against the RegisterServer, the TcpClient against pymodbus's server -- the same registers
either way, exception answers understood both ways -- and the client's own failures (no answer
in time, a mismatched answer) raised with what went wrong."""
import socket
import struct
import threading
import time

import pytest

from hyd_io_bridge.modbus_server import RegisterServer
from hyd_io_bridge.modbus_tcp import HEADER, ModbusLinkError, TcpClient
from hyd_io_bridge.register_map import INPUTS, OUTPUTS

from support.modbus_testing import RMAP, ImageServer, free_port, wait_for
from support.pymodbus_reference import ReferenceServer

IA, OA = RMAP.input_address, RMAP.output_address
SIZE = max(IA + len(INPUTS), OA + len(OUTPUTS))


@pytest.fixture
def ours():
    s = ImageServer(count_steps=False)
    yield s
    s.close()


@pytest.fixture
def pymodbus_client(ours):
    from pymodbus.client import ModbusTcpClient
    c = ModbusTcpClient("127.0.0.1", port=ours.port, timeout=1.0, retries=0)
    assert c.connect()
    yield c
    c.close()


@pytest.fixture
def reference():
    s = ReferenceServer(free_port(), range(SIZE))   # registers 0, 1, 2, ... at the start
    yield s
    s.close()


def connected(port: int, timeout_s: float = 0.5) -> TcpClient:
    c = TcpClient("127.0.0.1", port, 1, timeout_s)
    wait_for(c.connect, 10.0, f"a Modbus server on port {port}")
    return c


# ------------------------------------------------------------------ pymodbus -> our server
def test_pymodbus_reads_writes_and_exchanges_with_the_register_server(ours, pymodbus_client):
    c = pymodbus_client
    r = c.read_holding_registers(IA, count=len(INPUTS), device_id=1)
    assert not r.isError() and list(r.registers) == ours.inputs
    block = RMAP.encode_outputs(7, 2.5, 50e5, RMAP.decode_outputs([0] * len(OUTPUTS)).pattern)
    r = c.write_registers(OA, block, device_id=1)
    assert not r.isError() and ours.written == [block]
    r = c.readwrite_registers(read_address=OA, read_count=len(OUTPUTS), write_address=OA,
                              values=[v ^ 1 for v in block], device_id=1)
    assert not r.isError() and list(r.registers) == [v ^ 1 for v in block]   # written, then read
    assert ours.written[-1] == [v ^ 1 for v in block]
    r = c.write_register(OA, 123, device_id=1)   # function 6: one register of the block
    assert not r.isError() and ours.written[-1] == [123] + [v ^ 1 for v in block][1:]


def test_pymodbus_gets_exception_answers_for_what_the_server_does_not_serve(ours, pymodbus_client):
    c = pymodbus_client
    r = c.read_holding_registers(SIZE - 1, count=2, device_id=1)
    assert r.isError() and r.exception_code == 2          # illegal data address
    r = c.read_coils(0, count=1, device_id=1)
    assert r.isError() and r.exception_code == 1          # illegal function
    r = c.read_holding_registers(IA, count=1, device_id=9)
    assert r.isError() and r.exception_code == 11         # no such unit behind this server
    assert ours.written == []


# ------------------------------------------------------------------ our client -> pymodbus
def test_the_client_reads_writes_and_exchanges_with_pymodbus(reference):
    c = connected(reference.port)
    try:
        assert c.read_holding(IA, len(INPUTS)) == list(range(IA, IA + len(INPUTS)))
        c.write_registers(OA, [11, 22, 33])
        assert c.read_holding(OA, 3) == [11, 22, 33]
        got = c.read_write(OA, 4, OA + 1, [44, 55])         # write first, then read
        assert got == [11, 44, 55, OA + 3]
    finally:
        c.close()


def test_the_client_raises_pymodbus_exception_answers_with_their_code(reference):
    c = connected(reference.port)
    try:
        with pytest.raises(ModbusLinkError, match="exception 2"):
            c.read_holding(SIZE + 10, 2)
    finally:
        c.close()


# ------------------------------------------------------------------ the client's own failures
class SilentServer:
    """Accepts connections and reads, never answers -- or answers with transaction id + 1."""

    def __init__(self, wrong_id: bool = False):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.wrong_id = wrong_id
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        conn, _ = self.sock.accept()
        while True:
            data = conn.recv(260)
            if not data:
                return
            if self.wrong_id:
                tid, _, _, unit = HEADER.unpack(data[:HEADER.size])
                pdu = bytes((3, 2)) + struct.pack(">H", 0)
                conn.sendall(HEADER.pack(tid + 1, 0, len(pdu) + 1, unit) + pdu)


def test_an_unanswered_transaction_fails_after_the_timeout():
    s = SilentServer()
    c = connected(s.port, timeout_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(ModbusLinkError, match="no answer within 200 ms"):
        c.read_holding(0, 1)
    assert 0.19 <= time.monotonic() - t0 < 1.0
    c.close()


def test_an_answer_to_another_transaction_is_refused():
    s = SilentServer(wrong_id=True)
    c = connected(s.port)
    with pytest.raises(ModbusLinkError, match="an answer for transaction 2 .* to transaction 1"):
        c.read_holding(0, 1)
    c.close()


def test_a_port_taken_ends_the_server_with_the_reason(ours):
    ended: list[str] = []
    second = RegisterServer(RMAP, "127.0.0.1", ours.port, 1, lambda w: [0] * len(INPUTS),
                            ended.append)
    wait_for(lambda: ended, 5.0, "the second server's end")
    assert f"cannot listen on 127.0.0.1:{ours.port}" in ended[0], ended
    second.close()


def test_an_answer_that_came_in_time_is_taken_even_if_this_thread_looks_late():
    """The deadline is the answer's, not the reader's: a client thread held up past it (a
    stall of its own) still takes an answer already in the socket, and only then gives up."""
    a, b = socket.socketpair()
    c = TcpClient("unused", 0, 1, 0.2)
    c.sock = a
    try:
        b.sendall(b"\x00\x01\x00\x00\x00\x05\x01")
        assert c._recv(7, deadline=time.monotonic() - 1.0) == b"\x00\x01\x00\x00\x00\x05\x01"
        with pytest.raises(socket.timeout):
            c._recv(7, deadline=time.monotonic() - 1.0)   # nothing there: no waiting either
    finally:
        a.close()
        b.close()
