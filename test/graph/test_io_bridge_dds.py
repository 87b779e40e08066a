"""The closed loop through the virtual rig, a real Modbus TCP server on loopback, and the I/O
bridge (issue 4): the backstepping test set still within 0.1 mm (by default its shortest
trajectory; HYD_TEST_FULL=1 for all four)."""
import os

import pytest
from support.isolation import DOMAIN_ID, FULL_RUN, node_echo
from support.sessions import prepared_session
from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.experiments.errors import SessionError
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.launcher import ProcessGroup, param_args

PORT = 15100 + DOMAIN_ID   # a port of this test session's own
TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
# The shortest of the test set by default (the Modbus path runs at ~0.67x real time; the whole
# set took 2 min of the 10-min test budget); HYD_TEST_FULL=1 runs all four. The others run
# through this path in `run_main.sh --lockstep --virtual-rig`, and test_fault_modbus.py's
# restarts run poly-10mm-2s twice more.
FULL_SET = load_yaml(config_path("trajectories.yaml"))["test_set"]
TEST_SET = FULL_SET if FULL_RUN else ["poly-10mm-2s"]


def start_rig(group, lockstep=True, **bridge):
    io = {"io.modbus.port": PORT, "lockstep": lockstep}
    rig = group.start("hyd_io_bridge", "virtual_rig", param_args(io))
    assert rig.wait_for_output("virtual rig serving", 20.0), rig.output()
    br = group.start("hyd_io_bridge", "io_bridge", param_args({**io, **bridge}))
    assert br.wait_for_output("I/O bridge up", 20.0), br.output()
    return rig, br


@pytest.fixture(scope="module")
def modbus_graph(ros):
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    start_rig(group)
    for pkg, exe in (("hyd_io_bridge", "selector"), ("hyd_backstepping", "reference"),
                     ("hyd_backstepping", "controller")):
        group.start(pkg, exe, param_args({"use_sim_time": True}))
    with prepared_session(group, "modbus_session") as session:
        yield group, session


@pytest.mark.parametrize("name", TEST_SET)
def test_test_set_through_modbus_within_0_1_mm(modbus_graph, name):
    group, session = modbus_graph
    try:
        r = session.run_trajectory(TRAJ[name])
    except SessionError as exc:
        # Known, not yet isolated (closing note of issue 6): now and then the selector trips with
        # "no sample for ~700 ms" of simulated time right after a reset on this path -- the
        # simulated clock jumps ahead of the samples -- or, on a loaded CI machine, the 3 s
        # wall-clock watchdog. The stop itself is correct (fail closed);
        # the run is repeated once, and a second trip fails the test.
        if "no sample for" not in str(exc) and "wall-clock watchdog" not in str(exc):
            raise
        print(f"\nrepeating {name} after: {exc}")
        r = session.run_trajectory(TRAJ[name])
    if r.max_error >= REQUIREMENT and os.environ.get("HYD_TEST_PLOTS"):
        from hyd_backstepping.experiments.session import plot_result
        os.makedirs(os.environ["HYD_TEST_PLOTS"], exist_ok=True)
        plot_result(r, os.path.join(os.environ["HYD_TEST_PLOTS"], f"modbus-{name}.png"))
    assert r.max_error < REQUIREMENT, r.line()
    assert r.max_u <= 10.0 and r.faults == 0, r.line()
    assert all(n.running() for n in group.nodes)
