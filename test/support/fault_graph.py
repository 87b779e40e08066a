"""Helpers of the fault suite (issue 7): a running graph whose processes a test kills and
restarts by name, and the checks that the loop runs again afterwards."""
import contextlib
import os
import signal

from support.isolation import node_echo
from support.edge_testing import RAISED
from diagnostic_msgs.msg import DiagnosticArray
from trajectory_msgs.msg import JointTrajectory

from hyd_backstepping.experiments.errors import SessionError
from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.graph.start import start_node
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.units import NS_PER_S
from hyd_msgs_util.launcher import ProcessGroup
from hyd_msgs_util.stop_causes import StopCause

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
WATCHDOG_S = read_parameter_file(config_path("selector.yaml"), "selector")["safety.watchdog_s"]
RATE_HZ = read_parameter_file(config_path("plant_sim.yaml"), "plant_sim")["rate_hz"]
WINDOW_NS = 1_500_000_000
"""How long the loop must run after a restart and a reset (1.5 s of the rig's time) [ns]."""
FIRST_COMMAND_S = 0.2
"""The controller's first command reaches the pump within this of the reset's first row [s]."""


class Graph:
    """A running graph whose processes a test may kill and restart by name."""

    def __init__(self, specs, session_name):
        self.specs = {s.executable: s for s in specs}
        self.group = ProcessGroup(env=dict(os.environ), echo=node_echo())
        for spec in specs:
            start_node(self.group, spec)
        self.session = RigSession(session_name)
        self.restarted = None   # the newest process restarted (restart)
        self.pump: list[tuple[int, float]] = []      # (stamp [ns], u [V]) on the actuator topic
        self.diag: dict[str, dict] = {}              # newest /diagnostics values per node
        n = self.session.node
        # the actuator commands from their 50 Hz batches (every one, reliable), not the 1 kHz
        # loop topic: watching must not load the loop
        n.create_subscription(JointTrajectory, contract.PUMP_VOLTAGE_BATCH.name, self._on_pump,
                              contract.PUMP_VOLTAGE_BATCH.qos, raw=True)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, self._on_diag,
                              contract.DIAGNOSTICS.qos)

    def _on_pump(self, data):
        _, rows = messages.series_from_bytes(data, [contract.PUMP_CHANNEL])
        self.pump += [(stamp, u) for stamp, (u,) in rows]

    def _on_diag(self, msg):
        for st in msg.status:
            self.diag[st.name.split(":")[0]] = diagnostics.values_of(st)

    def node(self, name):
        return next(p for p in reversed(self.group.nodes) if p.name == name)

    def kill(self, name):
        proc = self.node(name)
        os.kill(proc.proc.pid, signal.SIGKILL)
        assert proc.wait(10.0) == -signal.SIGKILL
        return proc

    def restart(self, name):
        # reports from before the restart say nothing of the graph after it (seen: the killed
        # controller's last 'no fault' let loop_runs_again reset before the new one answered)
        self.diag.clear()
        self.restarted = start_node(self.group, self.specs[name])
        return self.restarted

    def others_running(self, *dead):
        """Every node not named in `dead` (by its newest process) still runs."""
        newest = {p.name: p for p in self.group.nodes}
        return {n: p.returncode for n, p in newest.items() if n not in dead and not p.running()}

    def stopped(self):
        return self.session.safety.get("stopped") == "True"

    def close(self):
        self.session.close()
        self.group.stop_all()


def wait_stopped(g: Graph, what: str, timeout=10.0) -> tuple[StopCause, str]:
    """Until the selector is latched; its (code, cause text)."""
    g.session.spin_until(g.stopped, timeout, f"an all-stop after {what}")
    return g.session.stop_code, g.session.safety.get("cause", "")


def run_short(g: Graph, expected: StopCause, name="poly-10mm-2s"):
    """Reset the expected all-stop, mode 1 and a short trajectory (lockstep): the graph works
    again."""
    r = g.session.run_trajectory(TRAJ[name], timeout=120.0, reset=(expected,))
    assert g.session.resets[-1][0] is expected
    return r


def loop_runs_again(g: Graph, expected: StopCause) -> str:
    """Real time: once the graph is whole again (RigSession.wait_for_graph: a restarted process is
    a new DDS participant, and the others discover it one by one -- the controller may get the new
    samples a while before the reference node does, and answers 0 V meanwhile; the selector may
    hear the restarted controller later still), reset, mode 1, and the controller's commands drive the pump for 1.5 s without a
    trip. The latched all-stop is reset only if its code is `expected`."""
    s = g.session
    # every node up and hearing the others: the selector the restarted controller too (its
    # count of controller commands grows), the controller the reference node (no fault)
    try:
        s.wait_for_graph(30.0)
    except SessionError as exc:   # what the nodes said is what tells why (seen once in CI)
        said = {f"{p.name} ({p.proc.pid})": p.output()[-1500:] for p in g.group.nodes}
        raise AssertionError(f"{exc}; the nodes' last output: {said}") from exc
    # and the restarted process at its real-time priority: it raises itself UP_AFTER_S after it
    # is up (node_main), and until then it runs at the normal priority beside the whole test
    # run (seen: the graph whole again, reset, and the restarted simulator's samples stopped
    # for 60 ms a moment later -- "no sample for 60 ms, so no controller command either")
    if g.restarted is not None:
        s.spin_until(lambda: any(w in g.restarted.output() for w in RAISED), 10.0,
                     f"the restarted {g.restarted.name} at its real-time priority")
    s.ensure_running(reset=(expected,))
    n = len(g.pump)
    s._pause(1.5)
    assert not g.stopped(), (f"the loop tripped after the restart: {s.safety.get('cause')}; "
                             f"selector: {g.diag.get('selector')}")
    # 1.5 s of the rig's time from the first command after the reset, in the 50 Hz batches
    # however late they come (seen on a slow spell: 791 counted in 1.5 s of this clock)
    s.spin_until(lambda: len(g.pump) > n, 10.0, "the pump commands after the reset")
    t0 = g.pump[n][0]
    s.spin_until(lambda: g.pump[-1][0] >= t0 + WINDOW_NS, 10.0,
                 "the pump commands of 1.5 s after the reset")
    return controller_drives([(t, u) for t, u in g.pump[n:] if t < t0 + WINDOW_NS])


def controller_drives(window: list[tuple[int, float]]) -> str:
    """The pump commands (stamp [ns], u [V]) of WINDOW_NS after a reset are the controller's:
    after the selector's own 0 V of the mode change (the rows in flight, tens of ms), every one is
    non-zero (an idle or faulted controller answers 0 V), and no two are further apart than the
    watchdog (the selector would trip on a longer silence). How many of the periods were
    answered is a figure of the machine's load, printed, not judged: on a VM with 20 % of its
    CPU stolen the loop answered 45-70 % of them (issue 16's CI: 482 in 1.5 s), and the
    benchmarks measure that (bench_control_loop)."""
    first = next((i for i, (_, u) in enumerate(window) if u != 0.0), None)
    assert first is not None, f"no controller command among the {len(window)} after the reset"
    t_first = (window[first][0] - window[0][0]) / NS_PER_S
    assert t_first < FIRST_COMMAND_S, f"the controller drove the pump only {t_first:.3f} s after the reset"
    driven = window[first:]
    zeros = [t for t, u in driven if u == 0.0]
    assert not zeros, (f"0 V on the pump {len(zeros)} times after the controller's first command, "
                       f"first {(zeros[0] - window[0][0]) / NS_PER_S:.3f} s after the reset")
    gap = max((b - a for (a, _), (b, _) in zip(driven, driven[1:])), default=0) / NS_PER_S
    assert gap < WATCHDOG_S, f"a {gap * 1e3:.0f} ms silence among the controller's commands"
    return (f"loop running again: {len(driven)} controller commands in 1.5 s "
            f"({len(driven) / (WINDOW_NS / NS_PER_S) / RATE_HZ:.0%} of the periods; longest gap "
            f"{gap * 1e3:.0f} ms, first {t_first * 1e3:.0f} ms after the reset)")


def first_of_the_stop(pump):
    """Index of the first command of the final all-zero tail of the actuator topic."""
    i = len(pump)
    while i > 0 and pump[i - 1][1] == 0.0:
        i -= 1
    return i


@contextlib.contextmanager
def running_graph(specs, session_name: str):
    """A Graph of `specs`, up and prepared (50 bar load, mode 1); closed afterwards."""
    g = Graph(specs, session_name)
    try:
        g.session.wait_for_graph()
        g.session.prepare_rig(LOAD_PRESSURE)
        yield g
    finally:
        g.close()
