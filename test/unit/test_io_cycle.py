"""The I/O bridge's ROS-free cycle (io_cycle.py, bridge_outputs.py) against a real Modbus TCP
server on loopback: the sample in SI, stamps on the rig's grid, a stale input image, inputs at
full scale, the lockstep answer matching against the virtual rig's register image, rule 3's
0 V + mode 2, refused outputs, and what a lost connection requests."""
import threading

import pytest

from hyd_io_bridge.bridge_outputs import ActuatorOutputs
from hyd_io_bridge.io_cycle import MAX_DRIFT_NS, IoCycle, Throttle
from hyd_io_bridge.modbus_link import ModbusLink
from hyd_io_bridge.register_map import INPUTS
from hyd_io_bridge.rig_image import VirtualRigImage
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

from support.modbus_testing import RMAP, ImageServer, RecordingSink, config, wait_for

P = 1_000_000
MODE1 = default_mode_table().mode(1).pattern
MODE2 = default_mode_table().mode(2).pattern
OFFSET = 0.1234


def make_cycle(lockstep=False, stale_polls=5, resend_s=0.05, timeout_s=0.2, throttle_s=60.0):
    sink = RecordingSink()
    outputs = ActuatorOutputs(RMAP, timeout_s, lockstep)
    # one warning of a kind per minute: within a test, a repeated warning must not be said twice
    cycle = IoCycle(RMAP, outputs, sink, P, lockstep, OFFSET,
                    {"stale_polls": stale_polls, "lockstep_resend_s": resend_s}, throttle_s)
    return cycle, outputs, sink


class Running:
    """The cycle's session on a link to `server`, in a thread of its own (as in the node)."""

    def __init__(self, cycle: IoCycle, server: ImageServer):
        self.cycle, self.errors = cycle, []
        self.link = ModbusLink(config(server.port), RMAP)
        assert self.link.connect()
        cycle.on_connect()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        try:
            self.cycle.session(self.link)
        except Exception as exc:  # noqa: BLE001 -- seen by the test
            self.errors.append(exc)

    def stop(self):
        self.cycle.stop.set()
        self.cycle.outputs.wake()
        self.thread.join(timeout=5.0)
        self.link.close()
        assert not self.thread.is_alive()


def test_real_time_samples_in_si_on_the_rigs_grid_and_outputs_only_once_known(server):
    cycle, outputs, sink = make_cycle()
    run = Running(cycle, server)
    try:
        wait_for(lambda: len(sink.samples) >= 50, 10.0, "50 samples")
        assert server.written == []                     # no valves, no load yet: reads only
        outputs.valves(MODE1)
        assert outputs.load_setpoint(50e5) == ""
        wait_for(lambda: server.written, 5.0, "an output image")
    finally:
        run.stop()
    assert not run.errors
    s = sink.samples[-1]
    assert s.x == pytest.approx(0.3734 - OFFSET) and s.x_raw == pytest.approx(0.3734)
    assert s.p_a == pytest.approx(52e5, abs=1e3) and s.p_b == pytest.approx(2e5, abs=1e3)
    steps = [round((b.stamp_ns - a.stamp_ns) / P) for a, b in zip(sink.samples, sink.samples[1:])]
    assert all(k >= 1 for k in steps)            # stamps: the rig's steps on the period grid
    assert all((b.stamp_ns - a.stamp_ns) % P == 0 for a, b in zip(sink.samples, sink.samples[1:]))
    out = RMAP.decode_outputs(server.written[-1])
    assert out.pattern == MODE1 and out.load_pressure == pytest.approx(50e5, abs=1e3)
    assert cycle.stats["samples"] == len(sink.samples) and sink.stops == []


def test_a_stale_input_image_is_never_published_and_requests_an_all_stop():
    frozen = ImageServer(count_steps=False)
    cycle, _, sink = make_cycle(stale_polls=5)
    run = Running(cycle, frozen)
    try:
        wait_for(lambda: sink.stops, 5.0, "the all-stop request")
    finally:
        run.stop()
        frozen.close()
    assert len(sink.samples) == 1                   # the first read; then the counter stood still
    assert sink.stops == ["input image stale"] and cycle.stats["stale_polls"] >= 5


def test_an_input_at_full_scale_is_nan_after_one_all_stop_naming_the_sensor():
    cycle, _, sink = make_cycle()
    good = RMAP.encode_inputs(1, 0.3734, 52e5, 50e5, 2e5, 0.004, False, False)
    top = list(good)
    top[INPUTS.index("p_a")] = 32767
    for k, image in enumerate([good, top, top, top, good]):
        cycle.publish_inputs(RMAP.decode_inputs(image), k * P)
    reason = "p_A at full scale (315 bar): sensor over range"
    assert sink.stops == [reason]                   # once per episode, before its first NaN
    assert [s.p_a != s.p_a for s in sink.samples] == [False, True, True, True, False]
    assert cycle.stats["over_range_episodes"] == 1 and cycle.stats["over_range_samples"] == 3
    assert sink.said("p_A reads in range again") == 1


def test_stamps_re_anchor_when_the_rig_drifts_from_this_pcs_clock():
    cycle, _, sink = make_cycle()
    sink.clock_ns = 10**12
    assert cycle.stamp_of(100) == 10**12
    sink.clock_ns += 3 * P + 200_000                 # read late: the stamp keeps the rig's grid
    assert cycle.stamp_of(103) == 10**12 + 3 * P
    sink.clock_ns += MAX_DRIFT_NS + 10 * P           # the rig's clock fell behind by > 50 ms
    assert cycle.stamp_of(104) == sink.clock_ns and sink.said("sample clock re-anchored") == 1
    assert cycle.stamp_of(90) == sink.clock_ns       # a step counter that went back: a new clock


def test_lockstep_one_period_per_answer_to_the_sample_sent_not_to_another():
    prm = default_rig_params()
    sim = RigSimulator(prm, SensorConfig(encoder_raw_offset=OFFSET, encoder_offset=OFFSET),
                       default_mode_table(), InitialConditions(0.25, 50e5, 1.98e5, MODE2), P)
    image, lock = VirtualRigImage(sim, RMAP, lockstep=True), threading.Lock()

    def access(outputs):
        with lock:
            if outputs is not None:
                image.write_outputs(outputs)
            return list(image.inputs)

    rig = ImageServer(access=access)
    cycle, outputs, sink = make_cycle(lockstep=True, resend_s=0.05)
    outputs.valves(MODE1)
    outputs.load_setpoint(50e5)
    run = Running(cycle, rig)
    try:
        for k in range(100):
            wait_for(lambda: len(sink.samples) > k, 5.0, f"sample {k}")
            stamp = sink.samples[k].stamp_ns
            assert stamp == k * P                     # step x period
            outputs.pump(stamp + 5 * P, 9.0, 0.0)     # answers another sample: no step
            outputs.pump(stamp, 4.0, 0.0)
        wait_for(lambda: len(sink.samples) > 100, 5.0, "sample 100")
        assert sim.step_count == 100 and sim.u == pytest.approx(4.0, abs=1e-3)
        n = len(sink.samples)
        wait_for(lambda: cycle.stats["resends"] >= 2, 5.0, "the unanswered sample sent again")
        assert all(s.stamp_ns == 100 * P for s in sink.samples[n - 1:])   # the same sample again
        said = sink.said("lockstep: no answer to the sample of step 100")
        assert said == 1 and cycle.stats["resends"] >= 2   # every resend counted, said once
    finally:
        run.stop()
        rig.close()
    assert not run.errors and sim.step_count == 100


def test_actuator_timeout_writes_0_v_and_mode_2_until_a_fresh_command():
    cycle, outputs, sink = make_cycle(timeout_s=0.05)
    assert cycle.image_realtime(0) is None                         # not driven yet: read only
    outputs.valves(MODE1)
    outputs.load_setpoint(50e5)
    assert outputs.pump(0, 3.0, now_s=1.0) == ("", False)
    assert outputs.image_realtime(1, now_s=1.04)[1] is False
    image, started = outputs.image_realtime(2, now_s=1.06)
    out = RMAP.decode_outputs(image.registers)
    assert started and (out.u, out.pattern) == (0.0, MODE2)
    assert out.load_pressure == pytest.approx(50e5, abs=1e3)        # the load setpoint stays
    assert outputs.pump(0, 3.0, now_s=1.2) == ("", True)            # fresh: the selector decides
    out = RMAP.decode_outputs(outputs.image_realtime(3, now_s=1.21)[0].registers)
    assert out.u == pytest.approx(3.0, abs=1e-3) and out.pattern == MODE1
    cycle.outputs.pump(0, 1.0, now_s=0.0)
    assert cycle.image_realtime(4) is not None and sink.said("actuator timeout:") == 1
    assert cycle.stats["actuator_timeouts"] == 2 and cycle.stats["actuator_timeout_active"]


def test_commands_the_outputs_cannot_carry_are_refused_never_clipped():
    cycle, outputs, sink = make_cycle()
    outputs.valves(MODE1)
    outputs.load_setpoint(50e5)
    reason, _ = outputs.pump(0, 10.5, now_s=0.0)
    assert "pump command refused" in reason and "+-10 V" in reason and outputs.u == 0.0
    assert "load setpoint refused" in outputs.load_setpoint(400e5) and outputs.load == 50e5
    # an image the converter cannot carry after all (a map whose range does not suit it)
    outputs.u = 12.0
    for k in range(3):
        out = RMAP.decode_outputs(cycle.image(k))
        assert (out.u, out.pattern) == (0.0, MODE2)
    assert len(sink.stops) == 1 and "output refused" in sink.stops[0]   # once while it lasts
    assert outputs.refused_outputs == 3


def test_a_lost_connection_requests_an_all_stop_one_never_made_does_not():
    cycle, _, sink = make_cycle()
    cycle.on_lost("cannot connect")
    assert sink.stops == [] and sink.said("no Modbus connection yet") == 1
    cycle.on_connect()
    cycle.last = RMAP.decode_inputs(RMAP.encode_inputs(1, 0.3, 0, 0, 0, 0, False, False))
    cycle.on_lost("timeout")
    assert sink.stops == ["Modbus connection lost (timeout)"] and cycle.last is None
    assert not cycle.connected and cycle.stats["errors"] == 2


def test_throttle_one_line_per_kind_per_interval():
    t = Throttle(interval_s=60.0)
    assert t.due("unanswered") and not t.due("unanswered")
    assert t.due("re-anchored")                     # another kind: its own interval
    assert Throttle(interval_s=0.0).due("x")
