"""Inputs at full scale over the real Modbus path (issue 12, rule 8): the I/O bridge against a
Modbus TCP server of this test's own on loopback, whose input registers the test sets -- p_A at
its converter's top code -- with a selector running. The latched all-stop names the sensor, the
sample carries NaN for p_A (and only p_A), the bridge says so once per episode and counts it on
/diagnostics. And a register map whose pressure full scale lies below the system limit is
refused at start with the reason.

The server is pymodbus (the reference the project's own Modbus TCP is held against: the bridge's
client talks to it here) with the virtual rig's register map: the
step counter moves on every read, as a live I/O module's does, so the bridge runs in real time;
the other registers hold what the test put there (the virtual rig's plant could not be driven to
315 bar: its relief valve opens at 250)."""
from __future__ import annotations

import math
import threading

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool

from support.isolation import DOMAIN_ID
from support.pymodbus_reference import ReferenceServer
from hyd_io_bridge.register_map import INPUTS, OUTPUTS
from support.rig_testing import every_message
from hyd_msgs_util import contract, diagnostics
from hyd_io_bridge.bridge_params import default_register_map
from hyd_msgs_util.launcher import param_args

PORT = 15500 + DOMAIN_ID   # a port of this test session's own
RMAP = default_register_map()
P_A_REGISTER = INPUTS.index("p_a")
REASON = "p_A at full scale (315 bar): sensor over range"
# the bridge polls at 200 Hz here (not 1 kHz): this test is about what a sample carries, not
# timing, and the machine is shared; normal scheduling for the same reason
NODE_PARAMS = {"realtime.thread_priority": 0, "realtime.lock_memory": False}


class FixedRegisterServer:
    """pymodbus's server (support/pymodbus_reference.py) serving `inputs` at the map's input
    block; the step counter (the first two registers) counts the reads."""

    def __init__(self, port: int):
        self.port = port
        self.inputs = RMAP.encode_inputs(0, 0.3734, 52e5, 50e5, 2e5, 0.004, False, False)
        self.step = 0
        self._lock = threading.Lock()
        size = max(RMAP.input_address + len(INPUTS), RMAP.output_address + len(OUTPUTS))
        self._server = ReferenceServer(port, [0] * size, self._action)

    def set_register(self, name: str, counts: int) -> None:
        """An input register (INPUTS name) to signed `counts` from the next read on."""
        with self._lock:
            self.inputs[INPUTS.index(name)] = counts & 0xFFFF

    async def _action(self, func_code, start_address, address, count, registers, values):
        ia = RMAP.input_address
        with self._lock:
            self.step += 1
            image = list(self.inputs)
            image[0], image[1] = self.step >> 16 & 0xFFFF, self.step & 0xFFFF
            registers[ia - start_address:ia - start_address + len(INPUTS)] = image
        return None

    def close(self) -> None:
        try:
            self._server.close()
        except Exception:  # noqa: BLE001 -- the server may not have started: nothing to stop
            pass


@pytest.fixture
def server():
    s = FixedRegisterServer(PORT)
    yield s
    s.close()


def p_a_of(msg: JointState) -> float:
    return msg.position[list(msg.name).index("p_A")]


def bridge_values(diag: list) -> dict:
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith("io_bridge"):
                return diagnostics.values_of(st)
    return {}


def test_p_a_at_full_scale_latches_the_selector_naming_the_sensor_and_reads_nan(server, processes,
                                                                                 probe):
    io = {"io.modbus.port": PORT, "rate_hz": 200.0, **NODE_PARAMS}
    bridge = processes.start("hyd_io_bridge", "io_bridge", param_args(io))
    sel = processes.start("hyd_io_bridge", "selector", param_args(NODE_PARAMS))
    assert bridge.wait_for_output("I/O bridge up", 20.0), bridge.output()
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    samples = probe.collect(contract.SAMPLE, JointState)
    state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
    requests = probe.collect(contract.ALL_STOP_REQUEST, String, every_message(contract.ALL_STOP_REQUEST))
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    probe.spin_until(lambda: len(samples) > 20 and state, 20.0, "samples from the bridge")
    assert not server._server.failed, server._server.failed
    assert all(math.isfinite(v) for m in samples for v in m.position)
    assert p_a_of(samples[-1]) == pytest.approx(52e5, abs=315e5 / 32768)
    # a fresh selector is idle (mode 2, not latched); no controller here: manual operation (the
    # selector answers every sample itself)
    idle = diagnostics.values_of(state[-1])
    assert (idle["stopped"], idle["mode"], idle["cause_code"]) == ("False", "2", "NONE"), idle
    assert probe.call(SetBool, contract.SELECTOR_MANUAL_SERVICE, SetBool.Request(data=True)).success
    n_requests = len(requests)

    # p_A at the top code: unknown -- the selector latches with the sensor named
    n = len(samples)
    server.set_register("p_a", 32767)
    probe.spin_until(lambda: diagnostics.values_of(state[-1])["stopped"] == "True", 5.0, "an all-stop")
    # The bridge requests the stop before it publishes the NaN, but the two topics reach the
    # selector in either order (seen in a full run: the NaN first): whichever latched, the
    # state names the sensor's reason -- as the cause, or among the causes that came after
    def named() -> bool:
        v = diagnostics.values_of(state[-1])
        return REASON in v["cause"] or REASON in v["also"]
    probe.spin_until(named, 5.0, lambda: f"{REASON!r} in the selector's state {diagnostics.values_of(state[-1])}")
    latched = diagnostics.values_of(state[-1])
    if REASON in latched["cause"]:
        assert latched["cause_code"] == "REQUEST", latched
    else:
        assert latched["cause"] == "bad sample: channel 'p_A' is not finite (nan)", latched
    # (the probe hears the request on its own subscription, maybe after the selector did)
    probe.spin_until(lambda: len(requests) > n_requests, 5.0, "the bridge's all-stop request")
    assert requests[n_requests].data == f"I/O bridge: {REASON}"
    probe.spin_until(lambda: any(math.isnan(p_a_of(m)) for m in samples[n:]), 5.0, "a NaN sample")
    bad = [m for m in samples[n:] if math.isnan(p_a_of(m))]
    assert all(math.isfinite(v) for m in bad for name, v in zip(m.name, m.position) if name != "p_A")
    # an episode is said once, however many samples it lasts; /diagnostics counts it
    k = len(samples)
    probe.spin_until(lambda: len(samples) > k + 100, 10.0, "more samples over range")
    assert all(math.isnan(p_a_of(m)) for m in samples[k:])
    assert bridge.output().count(REASON) == 1, bridge.output()
    assert len(requests) == n_requests + 1
    probe.spin_until(lambda: bridge_values(diag).get("over_range") == "p_A", 5.0, "diagnostics")
    v = bridge_values(diag)
    assert v["over_range_episodes"] == "1" and int(v["over_range_samples"]) >= 1, v

    # one count inside full scale is a reading again; the next time at full scale is a new episode
    server.set_register("p_a", 32766)
    probe.spin_until(lambda: "p_A reads in range again" in bridge.output(), 5.0,
                     "p_A back in range")
    k = len(samples)
    probe.spin_until(lambda: len(samples) > k + 5, 5.0, "samples in range")
    assert p_a_of(samples[-1]) == pytest.approx(32766 / 32768 * 315e5)
    server.set_register("p_a", -32768)    # the bottom code: unknown as well
    probe.spin_until(lambda: len(requests) == n_requests + 2, 5.0, "the second episode's request")
    assert requests[-1].data == f"I/O bridge: {REASON}"
    probe.spin_until(lambda: bridge_values(diag).get("over_range_episodes") == "2", 5.0,
                     "the second episode on /diagnostics")
    assert bridge.running() and sel.running()


def test_a_pressure_full_scale_below_the_system_limit_is_refused_at_start(processes):
    """Issue 12, rule 1: 240 bar full scale could never show a pressure above 250 bar."""
    br = processes.start("hyd_io_bridge", "io_bridge", param_args(
        {"io.modbus.port": PORT + 1, "sensors.pressure_bar_per_unit": 240.0, **NODE_PARAMS}))
    assert br.wait(20.0) == 2, br.output()
    assert "pressure_bar_per_unit = 240 bar/unit" in br.output()
    assert "250 bar system limit" in br.output()
