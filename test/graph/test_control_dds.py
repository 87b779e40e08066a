"""The closed loop over real DDS between real processes: simulator (lockstep, realistic sensors),
reference node and backstepping controller; and the controller's safe states.

Acceptance (issue 3): each trajectory of the test set, 50 bar load, from rest at its start, keeps
the true position within 0.1 mm of the reference over the whole run with |u| <= 10 V; a gain
change through the parameter services mid-run keeps tracking."""
import os

import numpy as np
import pytest
from support.isolation import FULL_RUN, node_echo
from support.sessions import prepared_session
from support.rig_testing import every_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.graph.start import start_graph
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract, messages
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.launcher import ProcessGroup

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
# The 20 s polynomial, the 15 s sine and the 10 s sine run here with HYD_TEST_FULL=1 (the 8-minute
# budget); they run ROS-free in test_backstepping_core and over DDS in the main job (`run_main.sh`,
# real time, and `--lockstep`) -- and the 10 s sine through this graph in the gain-change test
# below, which holds it to the same requirement.
TEST_SET = [n for n in load_yaml(config_path("trajectories.yaml"))["test_set"]
            if FULL_RUN or n == "poly-10mm-2s"]


@pytest.fixture(scope="module")
def graph(ros):
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    start_graph(group, lockstep=True)
    with prepared_session(group, "test_session") as session:
        yield group, session


@pytest.mark.parametrize("name", TEST_SET)
def test_test_set_tracks_within_0_1_mm(graph, name):
    group, session = graph
    r = session.run_trajectory(TRAJ[name])
    assert len(r.t) == round(TRAJ[name].duration * 1000) + 1  # every sample of the run was seen
    assert r.max_error < REQUIREMENT, r.line()
    assert r.max_u <= 10.0
    assert r.faults == 0, r.line()
    assert all(n.running() for n in group.nodes)


def test_gain_change_through_parameter_services_keeps_tracking(graph):
    group, session = graph
    u: dict[int, float] = {}
    sub = session.node.create_subscription(   # the topic's QoS with a deep queue
        JointState, contract.PUMP_VOLTAGE.name,
        lambda m: u.__setitem__(messages.ns_from_time(m.header.stamp), m.position[0]),
        every_message(contract.PUMP_VOLTAGE))
    change = {"gains.k1": 25.0, "gains.k3": 60.0, "gains.kf3": 120.0}
    try:
        r = session.run_trajectory(TRAJ["sine-2mm-0.5Hz"], gain_change=(4.0, change))
    finally:
        session.node.destroy_subscription(sub)
    assert r.max_error < REQUIREMENT, r.line()
    start = r.t[0]
    stamps = sorted(u)
    du = np.abs(np.diff([u[s] for s in stamps]))
    t = (np.array(stamps[1:]) - stamps[0]) * 1e-9
    around = du[(t > 3.9) & (t < 4.5)].max()   # the change lands at ~4 s and ramps over 0.2 s
    elsewhere = np.percentile(du[(t > 1.0) & (t < 3.8)], 99.9)
    assert around < 2.0 * elsewhere, (around, elsewhere)
    from support.rig_testing import Probe
    probe = Probe("gain_check")
    try:
        now = probe.get_parameters("backstepping_controller", list(change))
    finally:
        probe.close()
    assert now == change
    assert start == 0.0


def test_bad_parameters_are_refused_with_a_reason(graph, probe):
    res = probe.set_parameters("backstepping_controller", {"gains.kf3": 5000.0})
    assert not res[0].successful and "out of range" in res[0].reason  # a = kf T must stay <= 1
    res = probe.set_parameters("backstepping_controller", {"gains.k1": -1.0})
    assert not res[0].successful
    res = probe.set_parameters("backstepping_controller", {"observer.bandwidth": 5.0})
    assert not res[0].successful and "read-only" in res[0].reason
    res = probe.set_parameters("reference", {"trajectory": "no-such-move"})
    assert not res[0].successful and "no trajectory" in res[0].reason
    # the piston rests at the last run's end, not at poly-100mm-20s's start (0.20 m)
    res = probe.set_parameters("reference", {"trajectory": "poly-100mm-20s"})
    assert res[0].successful
    reply = probe.call(Trigger, contract.REFERENCE_START_SERVICE, Trigger.Request())
    assert not reply.success and "move it there first" in reply.message


def test_trajectory_change_while_running_is_refused_until_stopped(graph, probe):
    group, session = graph
    long_run = TRAJ["poly-100mm-20s"]
    session.start_trajectory(long_run)
    # accepting the change and running the old trajectory on would make the parameter lie
    res = probe.set_parameters("reference", {"trajectory": "sine-2mm-0.5Hz"})
    assert not res[0].successful and contract.REFERENCE_STOP_SERVICE in res[0].reason
    assert probe.get_parameters("reference", ["trajectory"]) == {"trajectory": long_run.name}
    session.stop_trajectory()
    res = probe.set_parameters("reference", {"trajectory": "sine-2mm-0.5Hz"})
    assert res[0].successful, res[0].reason
