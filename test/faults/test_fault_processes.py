"""Fault suite, part 1 (issue 7): processes of the running graph die -- real processes, real DDS.

- The controller is SIGKILLed mid-move (real time, 1 kHz): the selector's watchdog stops the rig
  within its timeout plus one period, the piston holds, the reason is on /diagnostics.
- The simulator is SIGKILLed (real time): all-stop with the cause, the controller at 0 V, no
  other node ends; the simulator restarted, the graph recovers without restarting the others,
  and the all-stop stays latched until it is reset. (The Modbus path: test_fault_modbus.py.)
Figures are printed (pytest -s shows them).
"""
import re

import pytest
from support.fault_graph import (TRAJ, WATCHDOG_S, first_of_the_stop, loop_runs_again, running_graph,
                                 wait_stopped)

from hyd_backstepping.graph.spec import graph_nodes
from hyd_msgs_util.stop_causes import StopCause

PERIOD_S = 1e-3
# The graph runs with its configured limits (50 ms watchdog, 0.1 s sample timeout): its loop runs
# at a real-time priority on a core of its own (config/realtime.yaml), so a busy machine does not
# stall it past them. (Before, on this 2-core VM, these tests needed 3x the limits, repeated a
# kill cut short by a stall, and stayed out of the default run.)


@pytest.fixture(scope="module")
def real_time(ros):
    with running_graph(graph_nodes(lockstep=False), "fault_session_rt") as g:
        yield g


def kill_controller_mid_move(g):
    """Run poly-100mm-20s, SIGKILL the controller 5 s in (~6 mm/s), wait 3.5 s; the figures."""
    s = g.session
    start_ns = s.start_trajectory(TRAJ["poly-100mm-20s"])
    s.spin_until(lambda: s.rec.newest >= start_ns + 5_000_000_000 or g.stopped(), 60.0,
                 "the piston in mid-move")
    assert not g.stopped(), s.safety
    g.kill("controller")
    code, cause = wait_stopped(g, "the controller was killed")
    s._pause(3.5)
    i = first_of_the_stop(g.pump)
    assert 0 < i < len(g.pump) - 1000, "no zero-volt tail on the actuator topic"
    last_cmd, stop = g.pump[i - 1][0], g.pump[i][0]
    truth = s.rec.truth   # every sample's (the ground truth's batches are reliable)

    def x(stamp):
        assert stamp in truth, f"no true sample at {stamp}"
        return truth[stamp]
    return dict(code=code, cause=cause, reaction=(stop - last_cmd) * 1e-9,
                v=(x(last_cmd) - x(last_cmd - 100_000_000)) / 0.1, x0=x(stop),
                x1=x(stop + 1_000_000_000), x3=x(stop + 3_000_000_000))


def test_controller_killed_mid_move_trips_the_watchdog_and_the_piston_holds(real_time):
    g, s = real_time, real_time.session
    # The stop is due within the watchdog's timeout plus one period: the selector judges the
    # watchdog at every sample (10 ms margin for DDS delivery).
    bound = WATCHDOG_S + PERIOD_S + 0.010
    f = kill_controller_mid_move(g)
    # Two clocks: the selector judges the command's age by its arrival (its cause names the age
    # it saw), the topic's figure is in sample stamps -- the stop's sample against the one the
    # last command answered. The stamps' figure adds how late that last answer was and takes
    # off how late the stop's sample came: seen 49.0 ms in stamps with "none for 51 ms" (a late
    # stop sample) and 69.0 ms with the age within 61 ms (so the last answer had come ~18 ms
    # after its sample: the controller's lateness, not the watchdog's). The watchdog is judged
    # on the age; the stamps' figure is printed.
    age = re.search(r"none for (\d+) ms", f["cause"])
    print(f"\n  controller SIGKILL at {f['v'] * 1e3:.1f} mm/s: stop {f['reaction'] * 1e3:.1f} ms "
          f"after its last command in sample stamps, '{f['cause']}' (watchdog "
          f"{WATCHDOG_S * 1e3:.0f} ms + 1 period); piston moved "
          f"{(f['x1'] - f['x0']) * 1e6:.0f} um in the first second, then "
          f"{abs(f['x3'] - f['x1']) * 1e6:.1f} um in 2 s")
    assert f["code"] is StopCause.WATCHDOG and age, f["cause"]
    assert WATCHDOG_S * 1e3 <= int(age.group(1)) <= bound * 1e3, f["cause"]   # (rounded to 1 ms)
    assert abs(f["x1"] - f["x0"]) < 1.0e-3   # comes to rest (mode 2: chamber A relaxes)
    assert abs(f["x3"] - f["x1"]) < 20e-6    # and holds
    assert g.diag["selector"]["cause_code"] == "WATCHDOG"   # the reason, on /diagnostics too
    assert g.others_running("controller") == {}
    # the controller comes back: the all-stop is still latched until an explicit reset
    g.restart("controller")
    s.spin_until(lambda: "controller up" in g.node("controller").output(), 30.0,
                 "the restarted controller")
    s._pause(1.0)
    assert g.stopped()
    s.stop_trajectory()
    print(f"  after the restart: {loop_runs_again(g, StopCause.WATCHDOG)}")


def test_simulator_killed_stops_everything_safely_and_its_restart_recovers(real_time):
    g, s = real_time, real_time.session
    assert not g.stopped(), s.safety  # healthy first (the test before ends running again)
    g.kill("simulator")
    code, cause = wait_stopped(g, "the simulator was killed")
    assert code is StopCause.NO_SAMPLE, cause
    s.spin_until(lambda: g.diag.get("backstepping_controller", {}).get("fault", "").startswith("no sample"),
                 5.0, "the controller's 'no sample' fault")
    s._pause(0.3)
    assert g.pump[-1][1] == 0.0      # the pump at 0 V (the controller's own 0 V: its fault above)
    assert g.others_running("simulator") == {}
    g.restart("simulator")
    n = len(g.pump)
    s.spin_until(lambda: len(g.pump) > n + 500, 30.0, "the restarted simulator's samples answered")
    assert g.stopped() and all(u == 0.0 for _, u in g.pump[n:])   # latched: 0 V until a reset
    print(f"\n  simulator SIGKILL -> '{cause}'; after its restart: "
          f"{loop_runs_again(g, StopCause.NO_SAMPLE)}")
    assert g.others_running() == {}
