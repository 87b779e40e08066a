"""Relay identification and the PID baseline over real DDS between real processes (issue 5):
simulator in lockstep with realistic sensors, selector, identification node; then the reference
node and the PID controller tuned from the identification's result file.

Acceptance: identification converges at every default position; T_crit and A_osc within 3 % of
the limit cycle on the simulator's true position in the same run; R_crit, xi, omega_crit follow
by eq. (7.1)-(7.3); the fits are returned; an all-stop zeroes the actuators at once and aborts the sweep; the
Z-N PID is stable on the test set."""
import os
import shutil

import numpy as np
import pytest
from support.isolation import FULL_RUN, node_echo
import yaml
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from hyd_backstepping.nodes import identification_node as ident
from hyd_backstepping.experiments.identification_run import run_identification
from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.identification.limit_cycle import limit_cycle_from_signal
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE, REQUIREMENT
from hyd_backstepping.graph.start import start_controller, start_graph
from hyd_backstepping.identification.relay import critical_frequency, critical_gain, damping_ratio
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.stop_causes import StopCause
from hyd_msgs_util import contract, messages
from hyd_msgs_util.config_files import config_path, load_yaml, read_defaults
from hyd_msgs_util.launcher import ProcessGroup

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
TEST_SET = load_yaml(config_path("trajectories.yaml"))["test_set"]
DEFAULTS = read_defaults(ident.NODE_NAME, ["identification.yaml"])
# The default run sweeps four neighbouring positions (the configured nine over the stroke take a
# minute of the 10-minute budget: HYD_TEST_FULL=1, baseline_job, and ROS-free in
# test_relay_identification); the fits over positions need four.
SWEEP = (DEFAULTS["positions"] if FULL_RUN
         else [0.15, 0.20, 0.25, 0.30])
PERIOD_NS = 1_000_000


@pytest.fixture(scope="module")
def rig(ros, tmp_path_factory):
    out = tmp_path_factory.mktemp("identification")
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    start_graph(group, lockstep=True, controller="identification",
                controller_params={"output_dir": str(out), "positions": SWEEP})
    session = RigSession("identification_session")
    try:
        session.wait_for_nodes(["plant_sim", "selector", ident.NODE_NAME])
        session.wait_until_the_selector_hears(ident.NODE_NAME)   # before mode 1 (its docstring)
        session.prepare_rig(LOAD_PRESSURE)
        yield group, session, out
    finally:
        session.close()
        group.stop_all()


def true_limit_cycle(t: np.ndarray, x: np.ndarray) -> tuple[float, float, int]:
    """Period [s], amplitude [m] and whole cycles of the simulator's true oscillation in one relay
    window, from the samples the test's observer got. Its best-effort queue may lose a burst
    under load (seen in CI: 136 ms of a 575 ms window), and a gap hides crossings of the mean:
    each gap-free stretch is fitted on its own, the stretches weighted by their cycles."""
    breaks = np.flatnonzero(np.diff(t) > 1.5 * PERIOD_NS * 1e-9) + 1
    fits = []
    for ts, xs in zip(np.split(t, breaks), np.split(x, breaks)):
        try:
            fits.append(limit_cycle_from_signal(ts, xs))
        except ValueError:
            pass      # a stretch too short for two whole cycles
    cycles = sum(f.cycles for f in fits)
    assert fits, f"no two whole cycles of the truth in one stretch reached the test ({len(t)} samples)"
    return (sum(f.period * f.cycles for f in fits) / cycles,
            sum(f.amplitude * f.cycles for f in fits) / cycles, cycles)


def test_sweep_converges_everywhere_and_matches_the_true_limit_cycle(rig):
    group, session, out = rig
    session.rec.recording = True        # the simulator's true position, every sample
    try:
        result = run_identification(session, progress=lambda text: None)
    finally:
        session.rec.recording = False
    assert result["state"] == "done", result["reason"]
    # the PID test below starts from this result, whatever the comparisons here find
    shutil.copy(out / "result.yaml", out / "full_sweep.yaml")  # the next sweep overwrites it
    positions = result["positions"]
    assert [p["position_m"] for p in positions] == pytest.approx(SWEEP)
    stamps = np.array(sorted(session.rec.truth))
    x_true = np.array([session.rec.truth[s] for s in stamps])
    t = stamps * 1e-9
    print(f"\nidentification: {len(positions)} positions, {result['rig_time_s']:.1f} s rig time")
    for p in positions:
        t0, t1 = p["window_s"]
        window = (t >= t0 - 1e-6) & (t < t1 - 1e-6)
        period, amplitude, seen = true_limit_cycle(t[window], x_true[window])
        dT = p["t_crit_s"] / period - 1
        dA = p["a_osc_m"] / amplitude - 1
        print(f"  x {p['position_m'] * 1e3:5.1f} mm: T_crit {p['t_crit_s'] * 1e3:7.2f} ms "
              f"(true {period * 1e3:7.2f}, {dT * 100:+.2f} %), A_osc {p['a_osc_m'] * 1e6:6.1f} um "
              f"(true {amplitude * 1e6:6.1f}, {dA * 100:+.2f} %), {p['cycles']} cycles "
              f"({seen} in the truth), "
              f"omega_crit {p['omega_crit_rad_s']:.1f} rad/s, 2pi/T {p['omega_osc_rad_s']:.1f}, "
              f"xi {p['xi']:.3f}")
        assert abs(dT) < 0.03 and abs(dA) < 0.03, p
        # R_crit, xi and omega_crit follow from T_crit and A_osc by eq. (7.1)-(7.3)
        r = critical_gain(result["settings"]["relay_amplitude_v"], p["a_osc_m"],
                          result["settings"]["relay_hysteresis_m"])
        assert p["r_crit_v_per_m"] == pytest.approx(r, rel=1e-12)
        xi = damping_ratio(r * DEFAULTS["damping_position_unit"], p["t_crit_s"])
        assert p["xi"] == pytest.approx(xi, rel=1e-12)
        assert p["omega_crit_rad_s"] == pytest.approx(critical_frequency(p["t_crit_s"], xi), rel=1e-12)
        assert p["ziegler_nichols"]["PID"]["kp_v_per_m"] == pytest.approx(0.6 * r)
    fits = result["fits"]
    assert len(fits["omega_crit_vs_x"]) == 3 and len(fits["xi_vs_x"]) == 4
    # the same result as a file, with its plot
    assert yaml.safe_load((out / "result.yaml").read_text()) == result
    # the plot is drawn beside the loop, after the result: it comes within seconds
    png = out / "result.png"
    session.spin_until(lambda: png.exists() and png.stat().st_size > 10_000, 30.0, "the result plot")


def test_all_stop_during_a_sweep_zeroes_the_actuators_at_once_and_aborts_it(rig, probe):
    group, session, out = rig
    session.ensure_running()
    cmd, act = {}, {}

    def rows_into(d):
        def on(data):
            for stamp, (u,) in messages.series_from_bytes(data, [contract.PUMP_CHANNEL])[1]:
                d[stamp] = u
        return on
    # every command, from the 50 Hz batches (reliable, every row), not the 1 kHz loop topics:
    # the lockstep loop runs flat out at several kHz, and with a busy core beside it this process
    # fell behind on those -- it had heard only the idle 0 V from before the sweep when the
    # result came (2 CI runs of 4)
    probe.node.create_subscription(JointTrajectory, contract.CONTROL_COMMAND_BATCH.name,
                                   rows_into(cmd), contract.CONTROL_COMMAND_BATCH.qos, raw=True)
    probe.node.create_subscription(JointTrajectory, contract.PUMP_VOLTAGE_BATCH.name,
                                   rows_into(act), contract.PUMP_VOLTAGE_BATCH.qos, raw=True)
    progress, results = [], []
    probe.node.create_subscription(String, ident.PROGRESS_TOPIC, lambda m: progress.append(m.data),
                                   ident.LATCHED)
    # positions are a live parameter: a short sweep starting where the last one ended
    # (three positions: the all-stop must find the sweep still running on a slow machine)
    res = probe.set_parameters(ident.NODE_NAME, {"positions": [SWEEP[-1], SWEEP[-1] - 0.05,
                                                                SWEEP[-1] - 0.10]})
    assert res[0].successful, res[0].reason
    res = probe.set_parameters(ident.NODE_NAME, {"positions": [0.45, 0.9]})
    assert not res[0].successful and "stroke" in res[0].reason
    probe.spin_for(0.3)
    probe.node.create_subscription(String, ident.RESULT_TOPIC, lambda m: results.append(m.data),
                                   ident.LATCHED)
    probe.spin_for(0.3)
    results.clear()   # the latched result of the first sweep
    progress.clear()  # and its latched last progress report
    assert probe.call(Trigger, ident.START_SERVICE, Trigger.Request()).success
    # the relay phase, and this probe hearing the relay on the actuators: its subscriptions are
    # new, and under load the publishers discover them late
    probe.spin_until(lambda: progress and "relay" in progress[-1], 60.0, "the relay phase")
    probe.spin_until(lambda: sum(1 for u in act.values() if u != 0.0) > 100, 30.0,
                     "the relay's commands on the actuators")
    probe.spin_for(0.2)
    reply = probe.call(Trigger, contract.SELECTOR_ALL_STOP_SERVICE, Trigger.Request())
    assert reply.success, reply.message
    probe.spin_until(lambda: results, 30.0, "the aborted sweep's result")
    result = yaml.safe_load(results[-1])
    assert result["state"] == "aborted" and "all-stop" in result["reason"], result["reason"]
    # The stop: the first 0 V on the actuators after the relay drove them (up to then +-A).
    driven = sorted(s for s, u in act.items() if u != 0.0)
    assert driven, f"the relay never drove the actuators ({len(cmd)} commands, {len(act)} heard)"

    def first_zero():
        return min((s for s, u in act.items() if u == 0.0 and s > driven[0]), default=None)
    # this process may still be working through the commands from before the stop (a reliable
    # queue; seen in CI with a busy core beside it): until it has heard 0.1 s of rig time after it
    probe.spin_until(lambda: first_zero() is not None and max(act) > first_zero() + 100 * PERIOD_NS
                     and max(cmd) > first_zero() + 100 * PERIOD_NS, 30.0,
                     "the actuator and relay commands after the all-stop")
    t_stop = first_zero()
    before = [s for s in sorted(act) if s < t_stop][-50:]
    assert len(before) == 50 and all(act[s] != 0.0 for s in before), "the relay was not running"
    # The actuators get 0 V from the stop on, whatever the relay says (the selector answers);
    # the relay itself learns of it from the latched safety state, a message on another topic:
    # at the same sample (when that message reaches it before the next sample, likely under
    # load), within one period here, within a few under full CI load (seen: 10) -- 20 is the
    # bound. (That the selector overrides a controller that goes on commanding:
    # test_selector_dds, with the test as the controller.)
    assert all(u == 0.0 for s, u in act.items() if s >= t_stop), "a nonzero actuator command"
    late = sorted(s for s, u in cmd.items() if s > t_stop + 20 * PERIOD_NS and u != 0.0)
    print(f"\nall-stop at stamp {t_stop}: relay commands after it at "
          f"{[(s - t_stop) // PERIOD_NS for s in sorted(cmd) if t_stop <= s <= t_stop + 3 * PERIOD_NS and cmd[s] != 0.0]} periods")
    assert not late, f"relay still commanding {len(late)} samples after the all-stop at {t_stop}"
    assert max(cmd) > t_stop + 10 * PERIOD_NS   # and the node went on answering (with 0 V)


def test_ziegler_nichols_pid_from_the_result_is_stable_on_the_test_set(rig):
    group, session, out = rig
    if not (out / "full_sweep.yaml").exists():
        pytest.fail("no identification result to tune the PID from: the sweep test did not finish")
    # From a known state: the all-stop test before this one latched the selector on request (a
    # probe's service call); reset that, and only that, with the relay node answering in mode 1.
    session._pause(0.5)
    session.ensure_running(reset=(StopCause.REQUEST,))
    for node in group.nodes:
        if node.name.startswith("identification"):
            node.stop()
    # A controller stopped in automatic operation: the selector's watchdog stops the rig (here
    # the wall-clock one, 3 s: in lockstep no rig time passes without an answer). The next
    # controller starts from that all-stop; its session resets that trip once the selector hears it.
    session.spin_until(lambda: session.safety.get("stopped") == "True", 30.0, "the all-stop")
    assert session.stop_code is StopCause.WATCHDOG, session.safety
    start_controller(group, True, "pid", {"tuning.file": str(out / "full_sweep.yaml"),
                                          "tuning.kind": "PID", "tuning.position": 0.25})
    group.start("hyd_backstepping", "reference", ["-p", "use_sim_time:=true"])
    pid = RigSession("pid_session", controller="pid_controller")
    try:
        pid.wait_for_graph()
        pid.prepare_rig(LOAD_PRESSURE, reset=(StopCause.WATCHDOG,))
        assert [code for code, _ in pid.resets] == [StopCause.WATCHDOG]
        assert float(pid.rec.controller["gain_kp"]) == pytest.approx(
            yaml.safe_load((out / "full_sweep.yaml").read_text())["positions"][SWEEP.index(0.25)]
            ["ziegler_nichols"]["PID"]["kp_v_per_m"])
        print()
        # one of the test set over DDS (the shortest, 4 s), two with HYD_TEST_FULL=1 (the whole set runs ROS-free in
        # test_pid_core and in baseline_job): the default run stays within its time budget
        for name in ("sine-2mm-0.5Hz", "poly-10mm-2s") if FULL_RUN else ("poly-10mm-2s",):
            r = pid.run_trajectory(TRAJ[name])
            print(f"  Z-N PID: {r.line()}")
            assert r.faults == 0
            # stable: the error stays bounded and settles in the final hold
            assert r.max_error < 0.5e-3, r.line()
            assert np.abs(r.error[-500:]).max() < REQUIREMENT, r.line()
    finally:
        pid.close()
