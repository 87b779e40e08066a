#!/usr/bin/env python3
"""Benchmark of the Modbus path's cost (hyd_io_bridge.modbus_tcp against pymodbus). Prints
figures; asserts nothing.

    test/bench/run.sh bench_modbus.py [--transactions 5000] [--short]

One function-23 transaction of the rig's register map (write the output block, read the input
image), back to back on loopback, client and server in this process: the client's CPU per
transaction (its thread's CPU clock) and the server's (the rest of the process's CPU), for
pymodbus's client and the TcpClient against the same server (the RegisterServer), and for
pymodbus's server and the RegisterServer under the same client (the TcpClient). At 1 kHz a
transaction's CPU in µs is its share of a core in tenths of a percent: the bridge and the virtual
rig share one core at SCHED_FIFO (config/realtime.yaml). Target: the project's client and server
together at most a third of pymodbus's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hyd_io_bridge.bridge_params import default_register_map
from hyd_io_bridge.modbus_server import RegisterServer
from hyd_io_bridge.modbus_tcp import TcpClient
from hyd_io_bridge.register_map import INPUTS, OUTPUTS

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # test/support
from support.pymodbus_reference import ReferenceServer  # noqa: E402

RMAP = default_register_map()
IA, OA = RMAP.input_address, RMAP.output_address
IMAGE = RMAP.encode_inputs(0, 0.3734, 52e5, 50e5, 2e5, 0.004, False, False)
BLOCK = RMAP.encode_outputs(7, 2.5, 50e5, RMAP.decode_outputs([0] * len(OUTPUTS)).pattern)


async def _serve_image(func_code, start_address, address, count, registers, values):
    """pymodbus's hook: every access sees IMAGE, as the RegisterServer's owner would give it."""
    registers[IA - start_address:IA - start_address + len(INPUTS)] = IMAGE


def ours_client(port: int):
    c = TcpClient("127.0.0.1", port, 1, 1.0)
    return c, (lambda: c.read_write(IA, len(INPUTS), OA, BLOCK)), c.close, c.connect


def pymodbus_client(port: int):
    from pymodbus.client import ModbusTcpClient
    c = ModbusTcpClient("127.0.0.1", port=port, timeout=1.0, retries=0)
    return c, (lambda: c.readwrite_registers(read_address=IA, read_count=len(INPUTS),
                                             write_address=OA, values=BLOCK, device_id=1)), \
        c.close, c.connect


def run(client_of, port: int, n: int) -> tuple[float, float, float]:
    """(wall, client CPU, server CPU) per transaction [µs]."""
    _, transact, close, connect = client_of(port)
    end = time.monotonic() + 10.0
    while not connect():
        assert time.monotonic() < end, f"no server on port {port}"
        time.sleep(0.05)
    for _ in range(min(200, n)):
        transact()
    t0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
    for _ in range(n):
        transact()
    t1, c1, p1 = time.perf_counter(), time.thread_time(), time.process_time()
    close()
    client = (c1 - c0) / n * 1e6
    return (t1 - t0) / n * 1e6, client, (p1 - p0) / n * 1e6 - client


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--transactions", type=int, default=5000)
    ap.add_argument("--port", type=int, default=16700)
    ap.add_argument("--short", action="store_true", help="300 transactions (the test run's mode)")
    a = ap.parse_args()
    n = 300 if a.short else a.transactions
    ours = RegisterServer(RMAP, "127.0.0.1", a.port, 1, lambda written: IMAGE, print)
    ref = ReferenceServer(a.port + 1, [0] * max(IA + len(INPUTS), OA + len(OUTPUTS)), _serve_image)
    try:
        rows = {"pymodbus client -> RegisterServer": run(pymodbus_client, a.port, n),
                "TcpClient -> RegisterServer": run(ours_client, a.port, n),
                "TcpClient -> pymodbus server": run(ours_client, a.port + 1, n)}
    finally:
        ours.close()
        ref.close()
    print(f"{n} function-23 transactions each, loopback, µs per transaction:")
    for name, (wall, client, server) in rows.items():
        print(f"  {name:36s} wall {wall:6.0f}  client CPU {client:5.0f}  server CPU {server:5.0f}")
    pc, oc = rows["pymodbus client -> RegisterServer"][1], rows["TcpClient -> RegisterServer"][1]
    ps, os_ = rows["TcpClient -> pymodbus server"][2], rows["TcpClient -> RegisterServer"][2]
    print(f"client CPU: TcpClient / pymodbus {oc / pc:.2f}; server CPU: RegisterServer / pymodbus "
          f"{os_ / ps:.2f}; both together {(oc + os_) / (pc + ps):.2f} (target <= 0.33)")
    print(f"at 1 kHz: bridge's client + virtual rig's server {(oc + os_) / 10:.0f} % of a core "
          f"(pymodbus: {(pc + ps) / 10:.0f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
