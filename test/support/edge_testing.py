"""Helpers of the actuator edge's safety tests (issue 12, rules 3 and 7; test_edge_safety_*.py):
the operator's side of a running graph, and the figures of a selector SIGKILLed mid-move."""
import os
import re
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, diagnostics, messages

MANUAL_V = 5.0           # V: ~6.4 mm/s in mode 1
MANUAL_PERIOD_S = 0.05   # the operator's panel re-sends its command at 20 Hz (a dead-man needs it)
AT_REST = 0.1e-3         # m/s: slower than this the piston is at rest (5 V drive: 6.4 mm/s)


class Operator:
    """The test's side: the selector's panel services, the manual command at 20 Hz, and what the
    rig's edge reports (safety state, /diagnostics, the true state from its 50 Hz batches)."""

    def __init__(self, probe, procs=()):
        self.probe = probe
        self.procs = procs   # the graph's processes, whose trouble a failed step shows
        self.state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
        self.diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
        self.truth: dict[int, tuple] = {}   # stamp [ns] -> (x, v) [m, m/s]
        probe.collect(contract.GROUND_TRUTH, JointTrajectory, callback=self._on_truth)
        # the selector's commands in their 50 Hz batches: it answers samples (not a 1 kHz topic here)
        self.answers = probe.collect(contract.PUMP_VOLTAGE_BATCH, JointTrajectory)
        self.pub_manual = probe.publisher(contract.MANUAL_COMMAND, JointState)
        self.manual_u = 0.0
        probe.node.create_timer(MANUAL_PERIOD_S, lambda: self.pub_manual.publish(
            messages.pump_voltage_msg(self.manual_u, 0)))

    def _on_truth(self, msg) -> None:
        for stamp, values in messages.ground_truth_from_bytes(serialize_message(msg)):
            self.truth[stamp] = (values["x"], values["v"])

    def values(self) -> dict:
        return diagnostics.values_of(self.state[-1]) if self.state else {}

    def trigger(self, service: str) -> Trigger.Response:
        return self.probe.call(Trigger, service, Trigger.Request())

    def trouble(self) -> str:
        """The graph's warnings and errors (the newest 12), for a failed step's message."""
        lines = [ln for p in self.procs for ln in p.output().splitlines()
                 if "[WARN]" in ln or "[ERROR]" in ln]
        return "\n".join(lines[-12:])

    def mode(self, n: int) -> None:
        reply = self.trigger(contract.SELECTOR_MODE_SERVICE.format(n=n))
        assert reply.success, f"{reply.message}\n{self.trouble()}"
        self.probe.spin_until(lambda: self.values().get("mode") == str(n)
                              and self.values().get("stopped") == "False", 5.0,
                              lambda: f"mode {n} (the selector's state: {self.values()})\n{self.trouble()}")

    def manual_on_and_unlatched(self) -> None:
        """Manual override (no controller in these graphs); the selector idle as it starts, or
        latched by the all-stop an earlier test of the module requested -- reset, that only."""
        self.probe.spin_until(lambda: self.state, 20.0, "the selector's safety state")
        self.probe.spin_for(0.2)   # the manual command (0 V) flowing first, as from a panel
        # the selector (idle or latched) answers the samples itself: once it does, it hears the
        # rig -- leaving idle before that trips on the sample timeout ("none has been received";
        # seen on the Modbus path, whose first samples come once the bridge has connected)
        n = len(self.answers)
        self.probe.spin_until(lambda: len(self.answers) > n + 1, 10.0, "the selector answering samples")
        assert self.probe.call(SetBool, contract.SELECTOR_MANUAL_SERVICE,
                               SetBool.Request(data=True)).success
        if self.values()["stopped"] == "True":
            assert self.values()["cause_code"] == "REQUEST", self.values()   # no other trip
            reply = self.trigger(contract.SELECTOR_RESET_SERVICE)
            assert reply.success, reply.message
        self.probe.spin_until(lambda: self.values().get("stopped") == "False", 5.0, "unlatched")

    def report(self, node: str) -> dict:
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name.startswith(node + ":"):
                    return {**diagnostics.values_of(st), "level": diagnostics.level_of(st)}
        return {}

    def v_newest(self) -> float:
        return self.truth[max(self.truth)][1] if self.truth else 0.0


ALLOWED, REFUSED = "moving the rig allowed", "moving the rig refused"
# The selector of these graphs: the sample timeout at the widest the rig allows (0.2 s). These
# tests judge the actuator edge (rules 3 and 7), and the selector here runs in manual mode, where
# its sample timeout is armed: stalls of the real-time sample path of 0.1-0.33 s were seen in full
# runs and are a finding of their own (the closing note of issue 12); the selector's configured
# limits are held by test_fault_processes.py with the real graph.
SELECTOR_PARAMS = {"safety.sample_timeout_s": 0.2}
RAISED = ("real time:", "real-time scheduling refused")   # a loop node's log, either way


def settled(*procs, seconds: float = 1.0) -> None:
    """Until every loop process has raised itself to its real-time priority, then `seconds`
    more, with the selector idle (it cannot trip then): the graph's start-up -- where a stall of
    ~0.3 s of the samples was seen in full runs, see the README's real-time section -- is over
    before a test leaves idle."""
    end = time.monotonic() + 20.0
    for proc in procs:
        while not any(words in proc.output() for words in RAISED):
            assert time.monotonic() < end, proc.output()[-2000:]
            time.sleep(0.05)
    time.sleep(seconds)


def hears(proc, verdict: str, after: int = 0) -> bool:
    """The node's newest verdict on moving the rig (its log, from offset `after` on) is `verdict`."""
    out = proc.output()[after:]
    return verdict in out and out.rfind(verdict) == max(out.rfind(ALLOWED), out.rfind(REFUSED))


def last_verdict(proc) -> str:
    """The node's newest log line with a verdict on moving the rig ('' if none yet)."""
    lines = [ln for ln in proc.output().splitlines() if ALLOWED in ln or REFUSED in ln]
    return lines[-1] if lines else ""


def kill_selector_mid_move(op: Operator, selector, edge: str, edge_proc, timeout_s: float,
                           zero_key: str) -> dict:
    """Drive at MANUAL_V in mode 1, SIGKILL the selector, wait for the edge's timeout report
    (`zero_key`: its value for the instant the outputs went to 0 V [ns]); the figures [ms] and
    what the assertions need (`timeouts_logged`: the edge process's timeout lines since the
    kill)."""
    probe = op.probe
    op.manual_on_and_unlatched()
    op.mode(1)
    op.manual_u = MANUAL_V
    probe.spin_until(lambda: op.v_newest() > 5e-3, 10.0, "the piston moving at ~6 mm/s")
    probe.spin_for(0.2)  # steady
    v_kill = op.v_newest()
    # the selector drives the piston up to the kill (no all-stop of its own: then it would be
    # its 0 V, not the edge's timeout, that stops the piston)
    assert v_kill > 5e-3 and op.values()["stopped"] == "False", (v_kill, op.values())
    # the edge's log from here on: its timeouts since the kill (one before it, at start-up, is
    # possible -- see below -- and the /diagnostics count may not show it yet: it is 1 Hz)
    mark = len(edge_proc.output())
    kill_ns = time.time_ns()   # the nodes' ROS clock is this system clock (real time)
    os.kill(selector.proc.pid, signal.SIGKILL)
    assert selector.wait(5.0) == -signal.SIGKILL
    # the timeout after the kill: its report's instant of 0 V lies after the kill (a count of
    # timeouts alone may be an earlier one's -- seen: a selector that stalled 0.2 s while it
    # started up, in idle at 0 V, had the edge time out once already)
    probe.spin_until(lambda: int(op.report(edge).get(zero_key, "0") or "0") >= kill_ns, 5.0,
                     f"the actuator timeout after the kill on {edge}'s /diagnostics")
    # the piston comes to rest (~0.1 s) and holds: its truth up to 0.5 s past the timeout, in
    # 50 Hz batches that may come late on a loaded machine -- waited for, not a fixed pause
    horizon = kill_ns + int((timeout_s + 0.5) * 1e9)
    probe.spin_until(lambda: op.truth and max(op.truth) > horizon, 10.0, "the truth after the kill")
    rep = op.report(edge)
    after = sorted((s, xv) for s, xv in op.truth.items() if s >= kill_ns)
    assert after and after[-1][0] > horizon, "no truth after the kill"
    # at rest: the first stamp from which |v| stays below AT_REST to the end
    i = len(after)
    while i > 0 and abs(after[i - 1][1][1]) < AT_REST:
        i -= 1
    assert i < len(after), f"the piston never came to rest: v = {after[-1][1][1]:.2e} m/s"
    rest_ns, x_rest = after[i][0], after[i][1][0]
    zero_ns = int(rep[zero_key])
    v_braking = next(xv[1] for st, xv in after if st >= zero_ns + 25_000_000)
    # the age of the newest command the edge had when it wrote 0 V, by its own clock (its cause)
    age = re.search(r"no actuator pump command for (\d+) ms", rep.get("actuator_timeout_cause", ""))
    assert age, rep
    zero_ms = (zero_ns - kill_ns) * 1e-6
    return dict(v_kill=v_kill, report=rep, age_ms=float(age.group(1)), zero_ms=zero_ms,
                silent_ms=zero_ms - float(age.group(1)),
                timeouts_logged=edge_proc.output()[mark:].count("actuator timeout:"),
                rest_ms=(rest_ns - kill_ns) * 1e-6, v_braking=v_braking,
                travel_um=(x_rest - after[0][1][0]) * 1e6, hold_um=abs(after[-1][1][0] - x_rest) * 1e6)


def check_the_stop(f: dict, timeout_s: float) -> None:
    """Exactly one timeout since the kill; 0 V + mode 2 once the newest command is older than the
    timeout (judged every 1 ms from its arrival: the age the edge names, up to 1 ms over, 10 ms
    for a late period); braking at once, at rest and holding.

    Two figures: the age is the edge's (rule 3); kill -> 0 V adds the time the selector had
    been silent before the kill -- its own delay, not the edge's (seen in CI: 0 V 215.6 and
    223 ms after the kill). That part must be >= 0, give or take a command on its way."""
    assert f["timeouts_logged"] == 1, f
    assert timeout_s * 1e3 <= f["age_ms"] <= timeout_s * 1e3 + 10.0, f
    assert f["silent_ms"] >= -5.0, f
    assert f["v_braking"] < 0.6 * f["v_kill"], f   # 25 ms after 0 V + mode 2: braking
    # mode 2 blocks the cylinder: chamber A relaxes (time constant ~25 ms at 50 bar, see the
    # controller-kill row of the README's faults table), below AT_REST ~100 ms after 0 V
    assert f["rest_ms"] - f["zero_ms"] <= 150.0, f
    assert f["hold_um"] < 20.0, f


def figures(what: str, f: dict, timeout_s: float) -> str:
    return (f"\n  {what}, selector SIGKILL at {f['v_kill'] * 1e3:.1f} mm/s: 0 V + mode 2 "
            f"{f['zero_ms']:.1f} ms after the kill, the newest command then {f['age_ms']:.0f} ms "
            f"old (actuator_timeout_s {timeout_s * 1e3:.0f} ms; the selector silent "
            f"{f['silent_ms']:.1f} ms before the kill), "
            f"piston below {AT_REST * 1e3:g} mm/s {f['rest_ms']:.1f} ms after it "
            f"({f['travel_um']:.0f} um travelled since the kill), then {f['hold_um']:.1f} um")


