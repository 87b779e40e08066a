"""The I/O bridge's Modbus link (modbus_link.py) against a real Modbus TCP server on loopback
(the virtual rig's, modbus_server.py): the register blocks read and written through the map,
a failed transaction raised, and the reconnection with a delay doubling from min to max."""
import threading
import time

import pytest

from hyd_io_bridge.modbus_link import Backoff, ModbusLink, run_with_reconnect
from hyd_msgs_util.valve_modes import default_mode_table

from support.modbus_testing import RMAP, ImageServer, config, free_port, wait_for

MODE1 = default_mode_table().mode(1).pattern


def test_a_read_and_a_function_23_transaction_through_the_register_map(server):
    link = ModbusLink(config(server.port), RMAP)
    assert link.connect()
    try:
        inp = link.transact(None)                       # outputs unknown: a read only
        assert inp.step == 1 and server.written == []
        assert inp.x_raw == pytest.approx(0.3734) and inp.p_a == pytest.approx(52e5, abs=1e3)
        outputs = RMAP.encode_outputs(7, 2.5, 50e5, MODE1)
        inp = link.transact(outputs)                    # write and read in one transaction
        assert inp.step > 1 and server.written == [outputs]   # (FC23: a write and a read access)
        back = RMAP.decode_outputs(server.written[0])
        assert (back.answer_step, back.pattern) == (7, MODE1) and back.u == pytest.approx(2.5, abs=1e-3)
    finally:
        link.close()


def test_a_dead_server_fails_the_transaction(server):
    link = ModbusLink(config(server.port, timeout_s=0.2), RMAP)
    assert link.connect()
    try:
        link.transact(None)
        server.close()
        with pytest.raises(Exception):   # ConnectionError, or pymodbus's own
            for _ in range(3):
                link.transact(None)
    finally:
        link.close()


def test_backoff_doubles_up_to_its_maximum_and_restarts_when_connected():
    b = Backoff(0.1, 0.5)
    delays = []
    for _ in range(5):
        delays.append(b.delay_s)
        b.grow()
    assert delays == pytest.approx([0.1, 0.2, 0.4, 0.5, 0.5])
    b.reset()
    assert b.delay_s == 0.1


def test_reconnects_with_backoff_until_the_server_comes_and_again_after_it_goes():
    port = free_port()   # no server on it yet
    stop = threading.Event()
    events: list[tuple[float, str]] = []
    sessions: list[int] = []

    def session(link):
        sessions.append(link.transact(None).step)
        while not stop.is_set():
            link.transact(None)
            time.sleep(0.01)

    def on(what):
        return lambda *a: events.append((time.monotonic(), what + (f": {a[0]}" if a else "")))

    t = threading.Thread(target=run_with_reconnect, daemon=True, args=(
        lambda: config(port, timeout_s=0.2, reconnect_min_s=0.05, reconnect_max_s=0.2), RMAP,
        stop, session, on("up"), on("lost"), on("retry")))
    t.start()
    try:
        wait_for(lambda: sum(e[1] == "retry" for e in events) >= 4, 10.0, "four retries")
        lost = [e for e in events if e[1].startswith("lost")]
        assert all("cannot connect" in e[1] for e in lost)
        gaps = [b[0] - a[0] for a, b in zip(lost, lost[1:])]
        assert gaps[0] >= 0.05 and gaps[1] >= 0.1 and gaps[2] >= 0.2   # 0.05, 0.1, 0.2 (the max)
        server = ImageServer(port=port)
        try:
            wait_for(lambda: sessions, 10.0, "a session once the server is up")
            assert any(e[1] == "up" for e in events)
            n = len(events)
        finally:
            server.close()
        wait_for(lambda: any(e[1].startswith("lost") for e in events[n:]), 10.0, "the loss")
    finally:
        stop.set()
        t.join(timeout=5.0)
    assert not t.is_alive()
