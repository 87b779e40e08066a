"""The controller's safe states over real DDS, with no other graph running: stale, missing and
unreferenced samples give 0 V and a fault on /diagnostics (the probe plays simulator and reference)."""
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.sample import MeasuredSample
from support.rig_testing import every_message


def fresh_sample(stamp_ns: int) -> JointState:
    return messages.sample_to_msg(MeasuredSample(stamp_ns, 0.25, 52.2e5, 1.98e5, 50e5, 0.0,
                                                 False, False, 0.25))


@pytest.fixture
def controller_alone(processes):
    ctrl = processes.start("hyd_backstepping", "controller")
    assert ctrl.wait_for_output("backstepping controller up", 20.0), ctrl.output()
    return ctrl


def controller_status(diag):
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith("backstepping_controller"):
                return st
    return None


def test_stale_missing_sample_and_reference_give_zero_volts_and_a_fault(controller_alone, probe):
    cmds = probe.collect(contract.CONTROL_COMMAND, JointState,
                         every_message(contract.CONTROL_COMMAND))
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    pub_s = probe.publisher(contract.SAMPLE, JointState)
    pub_r = probe.publisher(contract.REFERENCE, JointTrajectory)
    clock = probe.node.get_clock()
    last = [0]

    def feed_once(age_s=0.0, with_reference=True):
        stamp = max((clock.now().nanoseconds // 1_000_000) * 1_000_000 - int(age_s * 1e9),
                    last[0] + 1_000_000)
        last[0] = stamp
        if with_reference:
            pub_r.publish(messages.reference_chunk_bytes([(stamp, (0.25, 0.0, 0.0, 0.0))]))
        pub_s.publish(fresh_sample(stamp))
        probe.spin_for(0.001)

    def fault():
        st = controller_status(diag)
        return diagnostics.values_of(st)["fault"] if st is not None else "(no diagnostics)"

    def feed_until(cond, what, **kw):
        end = time.monotonic() + 10.0
        while not cond():
            assert time.monotonic() < end, f"timed out waiting for {what}; fault: {fault()!r}"
            feed_once(**kw)

    # healthy first: references and fresh samples give finite commands and no fault
    feed_until(lambda: len(cmds) > 200 and fault() == "", "healthy control")
    assert all(np.isfinite(m.position[0]) for m in cmds)
    # samples 1 s old: 0 V answering them, and the fault on /diagnostics at ERROR
    cmds.clear()
    last[0] = 0
    feed_until(lambda: "stale" in fault(), "a stale-sample fault", age_s=1.0)
    assert cmds and all(m.position[0] == 0.0 for m in cmds[-10:])
    assert diagnostics.level_of(controller_status(diag)) == diagnostics.ERROR
    # fresh again, then no samples at all for longer than stale_after_s: 0 V and a fault
    feed_until(lambda: fault() == "", "recovery")
    cmds.clear()
    probe.spin_until(lambda: "no sample" in fault(), 5.0, "a missing-sample fault")
    assert cmds and cmds[-1].position[0] == 0.0
    # fresh samples without references: 0 V, "no reference"
    cmds.clear()
    feed_until(lambda: "no reference" in fault() and len(cmds) > 20, "a missing-reference fault",
               with_reference=False)
    assert all(m.position[0] == 0.0 for m in cmds[-20:])
