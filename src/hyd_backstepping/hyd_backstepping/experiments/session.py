"""Running trajectories on the graph from outside, as an operator at the rig would.

`RigSession` owns a ROS node of its own. For each trajectory it puts the simulated rig at rest at
the trajectory's start (simulator parameters + reset), selects the trajectory on the reference
node, starts it, and records the true position by stamp until the reference reports the run done.
The figures are the acceptance's: max and RMS of the true (unquantised) position minus the
reference over the whole run -- the reference evaluated from the same trajectory definition the
reference node uses, at the same stamps -- and max |u| as the controller reports it in its
diagnostics. It reads the true position in its 50 Hz batches (/hyd/sim/ground_truth) and no
loop topic, so that watching costs the real-time graph little CPU -- and, reliable at that rate,
it gets every sample's truth. Used by the main job and by the closed-loop tests.

Long because it is one conversation with the selector, the simulator and the reference node
(idle, reset, mode, start, wait), whose steps depend on each other's states; the calls, the
evaluation and the plots are elsewhere (graph_client, tracking_run, plots).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from hyd_io_bridge.selector import LATCHED, NEVER_SAMPLED, STALE_SAMPLES
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.realtime import PENDING
from hyd_msgs_util.sample import GROUND_TRUTH_CHANNELS
from hyd_msgs_util.selector_state import HELD_AFTER_RESET, NO_STATE, RIG_RUNS
from hyd_msgs_util.stop_causes import StopCause
from hyd_msgs_util.units import NS_PER_S
from hyd_msgs_util.valve_modes import ALL_STOP_MODE, default_mode_table

from hyd_msgs_util.text_topics import DONE, RUNNING, ReferenceStatus, TextTopicError

from hyd_backstepping.experiments.errors import AllStopDuringRun, SessionError, UnexpectedAllStop
from hyd_backstepping.experiments.graph_client import GraphClient
from hyd_backstepping.experiments.tracking_run import TrackingRun, run_from_truth
from hyd_backstepping.reference.trajectories import Trajectory

SIM_NODE = contract.SIMULATOR_NODE
REFERENCE_NODE = contract.REFERENCE_NODE
CONTROLLER_NODE = contract.BACKSTEPPING_NODE
SELECTOR_NODE = contract.SELECTOR_NODE
WORKING_MODE = 1  # working cylinder forward: the mode the controller runs in
IDLE_MODE = ALL_STOP_MODE  # valves closed, 0 V: the rig may be reset or re-zeroed only here (or latched)


@dataclass
class _Recorder:
    truth: dict[int, float] = field(default_factory=dict)
    newest: int = -1  # newest truth stamp seen [ns]
    status: Optional[ReferenceStatus] = None
    recording: bool = False
    controller: dict[str, str] = field(default_factory=dict)  # latest diagnostics values
    controller_stamp: int = -1


class RigSession(GraphClient):
    """Operator-side access to a running graph (simulator, reference, controller)."""

    def __init__(self, name: str = "rig_session", controller: str = CONTROLLER_NODE):
        """`controller`: the node name of the position controller in the graph (the backstepping
        controller, or the PID baseline `pid_controller`)."""
        super().__init__(name)
        self.controller = controller
        self.rec = _Recorder()
        n = self.node
        # Batches of 20 samples, reliable (5 s deep): an evaluator that falls behind for a
        # moment still gets every sample (TrackingRun.missing counts any that did not come).
        n.create_subscription(JointTrajectory, contract.GROUND_TRUTH.name, self._on_truth,
                              contract.GROUND_TRUTH.qos, raw=True)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, self._on_diag,
                              contract.DIAGNOSTICS.qos)
        n.create_subscription(String, contract.REFERENCE_STATUS.name, self._on_status,
                              contract.REFERENCE_STATUS.qos)
        n.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                              contract.SAFETY_STATE.qos)
        self._sim_params = self.parameters_of(SIM_NODE)
        self._ref_params = self.parameters_of(REFERENCE_NODE)
        self._sel_params = self.parameters_of(SELECTOR_NODE)
        self._reset = n.create_client(Trigger, contract.SIM_RESET_SERVICE)
        self._start = n.create_client(Trigger, contract.REFERENCE_START_SERVICE)
        self._stop = n.create_client(Trigger, contract.REFERENCE_STOP_SERVICE)
        self._sel_reset = n.create_client(Trigger, contract.SELECTOR_RESET_SERVICE)
        self._sel_mode = n.create_client(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=WORKING_MODE))
        self._sel_idle = n.create_client(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=IDLE_MODE))
        self.safety: dict[str, str] = {}
        self._heard: Optional[int] = None  # controller commands the selector received (its report)
        self._heard_at = 0.0  # monotonic [s] of the selector's newest report
        self._realtime: dict[str, str] = {}  # node -> its process's scheduling (its "realtime" report)
        self.resets: list[tuple[StopCause, str]] = []
        """Every latched all-stop this session reset: (code, cause) -- a job's summary counts them."""
        self.log = print
        """Where the session says what it does on its own (a reset); a job may pass its logger."""

    def draining(self) -> bool:
        return self.rec.recording   # a run's truth comes in bursts of batches

    # ------------------------------------------------------------------ callbacks
    def _on_truth(self, data: bytes) -> None:
        if not self.rec.recording:
            return
        try:
            _, rows = messages.series_from_bytes(data, GROUND_TRUTH_CHANNELS)
        except messages.MessageError:
            return  # not the simulator's (the contract's channels are checked)
        for stamp, values in rows:
            self.rec.truth[stamp] = values[0]
            if stamp > self.rec.newest:
                self.rec.newest = stamp

    def _on_safety(self, msg: DiagnosticStatus) -> None:
        self.safety = diagnostics.values_of(msg)

    @property
    def stop_code(self) -> StopCause:
        """The code of the selector's latched all-stop (NONE if not latched)."""
        try:
            return StopCause.parse(self.safety.get("cause_code", ""))
        except ValueError:
            # fail closed: a state without a known code counts as a stop no one expects
            return StopCause.REQUEST if self.safety.get("stopped") != "False" else StopCause.NONE

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:  # taken also when not recording: wait_for_graph looks for it
            scheduling = diagnostics.values_of(st).get("realtime")
            if scheduling is not None:
                self._realtime[st.name.split(":")[0]] = scheduling
            if st.name.startswith("selector:"):
                self._heard = int(diagnostics.values_of(st).get("controller_commands", -1))
                self._heard_at = time.monotonic()
            if st.name.startswith(self.controller + ":"):
                self.rec.controller = diagnostics.values_of(st)
                self.rec.controller_stamp = messages.ns_from_time(msg.header.stamp)

    def _on_status(self, msg: String) -> None:
        try:
            self.rec.status = ReferenceStatus.parse(msg.data)
        except TextTopicError:
            pass

    # ------------------------------------------------------------------ operations
    def wait_for_graph(self, timeout: float = 60.0) -> None:
        """Until the simulator, the selector, the reference node and the controller all answer
        (parameter services up, a first controller report) and hear each other (the selector the
        controller, the controller the reference node): a run must not start without them."""
        for client, node in ((self._sim_params, SIM_NODE), (self._sel_params, SELECTOR_NODE),
                             (self._ref_params, REFERENCE_NODE),
                             (self.parameters_of(self.controller), self.controller)):
            self.spin_until(client.services_are_ready, timeout, f"{node} to come up")
        self.spin_until(lambda: bool(self.rec.controller), timeout, "a controller report")
        self.spin_until(lambda: bool(self.safety), timeout, "the selector's safety state")
        # The loop's processes at their scheduling: a loop node raises itself to its real-time
        # priority 0.5 s after it is up (node_main.raise_when_up); until then it runs at the
        # normal priority, and a run started then answers late under load (seen: the first
        # run of a fresh real-time graph tripped a 50 ms watchdog -- "none for 67 ms").
        loop = (SIM_NODE, SELECTOR_NODE, self.controller)
        self.spin_until(
            lambda: all(self._realtime.get(n, PENDING) != PENDING for n in loop)
            and PENDING not in self._realtime.values(), timeout,
            lambda: "the loop's processes raised to their scheduling (reported: "
                    f"{ {n: self._realtime.get(n, 'nothing yet') for n in loop} })")
        # Up is not connected: until the selector has discovered the controller's publisher it
        # hears nothing, and in automatic operation its watchdog trips (seen after a controller
        # change under load, in the middle of the next run). Wait until its count of controller
        # commands grows from its latest report on (a controller that stopped before this one
        # started adds nothing to it any more).
        self.wait_until_the_selector_hears(self.controller, timeout)
        # likewise the controller and the reference node: a controller that has not discovered
        # the reference node's publisher answers 0 V for want of points (seen: a PID controller
        # and a reference node started together faulted on the first 150 samples of the run)
        self.spin_until(lambda: self.rec.controller.get("fault") == "", timeout,
                        lambda: f"{self.controller} answering with references (no fault in its "
                                f"report; its last: {self.rec.controller.get('fault')!r}, "
                                f"{self.rec.controller.get('faults')} faults)")

    def wait_until_the_selector_hears(self, node: str, timeout: float = 60.0) -> None:
        """Until the selector's count of controller commands grows from its latest report on:
        it has discovered the publisher of `node` (the node that answers the samples) and hears
        it. Up is not connected: selected into mode 1 before that, the selector forwards nothing
        and its watchdog trips (seen in CI: a lockstep identification sweep tripped the 3 s
        wall-clock watchdog with no answer ever heard -- "last answer for the sample of none")."""
        self.spin_until(lambda: self._heard is not None, timeout, "a selector report")
        mark = self._heard

        def seen() -> str:   # what a timeout says: was the selector silent, or the controller?
            c = self.rec.controller
            return (f"the selector to hear {node} (its count of controller commands {self._heard}, "
                    f"unchanged; its newest report {time.monotonic() - self._heard_at:.1f} s ago; "
                    f"the controller's newest: commands {c.get('commands')}, fault "
                    f"{c.get('fault')!r}, realtime {self._realtime.get(node)!r})")
        self.spin_until(lambda: self._heard > mark, timeout, seen)

    def wait_for_nodes(self, nodes: Sequence[str], timeout: float = 60.0) -> None:
        """Until these nodes' parameter services answer, and the selector's safety state is in."""
        for node in nodes:
            client = self.parameters_of(node)
            self.spin_until(client.services_are_ready, timeout, f"{node} to come up")
        self.spin_until(lambda: bool(self.safety), timeout, "the selector's safety state")

    def prepare_rig(self, load_pressure: float, reset: Sequence[StopCause] = ()) -> None:
        """Load pressure on the selector and mode 1 (working cylinder forward) selected --
        through the selector, the only path to the valves. A fresh graph is idle (mode 2, not
        latched): a latched selector here is a trip no one expected (UnexpectedAllStop) unless
        its code is in `reset`."""
        self._load = float(load_pressure)
        self._pattern = list(default_mode_table().mode(WORKING_MODE).pattern)
        self._set(self._sel_params, SELECTOR_NODE, {"load_pressure": self._load}, 30.0)
        self.ensure_running(reset)

    def ensure_running(self, reset: Sequence[StopCause] = ()) -> None:
        """Select the working mode; SessionError if refused. A latched all-stop whose code is in
        `reset` is reset first -- logged with its cause and counted in `resets`; any other
        latched stop raises UnexpectedAllStop and stays latched."""
        latched_seen, stale_until = False, time.monotonic() + 10.0
        while True:
            if self.safety.get("stopped") == "True":
                self._reset_all_stop(reset)
            reply = self._call(self._sel_mode, contract.SELECTOR_MODE_SERVICE.format(n=WORKING_MODE),
                               30.0)
            if reply.success:
                break
            if not latched_seen and LATCHED in reply.message:
                # a trip an instant ago, its state message not here yet: wait for it; it is
                # reset only if it is one of those expected
                latched_seen = True
                self.spin_until(lambda: self.safety.get("stopped") == "True", 10.0,
                                "the selector's all-stop state")
                continue
            if (STALE_SAMPLES in reply.message or NEVER_SAMPLED in reply.message) \
                    and time.monotonic() < stale_until:
                # the idle selector had no fresh sample, or none yet (a graph starting up: the
                # parameter services answer before the first sample has crossed; or a stall of
                # the machine): the rig is not moved without one -- ask again a moment later
                self._pause(0.2)
                continue
            raise SessionError(f"selector refused mode {WORKING_MODE}: {reply.message}")
        self.spin_until(lambda: self.safety.get("mode") == str(WORKING_MODE)
                        and self.safety.get("stopped") == "False", 10.0, "mode 1 on the selector")

    def idle(self) -> None:
        """Mode 2 (0 V, valves closed) on the selector, unless latched already: the state in which
        the rig may be reset or re-zeroed (the simulator and the bridge refuse it otherwise)."""
        if self.safety.get("stopped") == "True":
            return
        reply = self._call(self._sel_idle, contract.SELECTOR_MODE_SERVICE.format(n=IDLE_MODE), 30.0)
        if not reply.success:
            raise SessionError(f"selector refused mode {IDLE_MODE}: {reply.message}")
        self.spin_until(lambda: self.safety.get("stopped") == "True" or (
            self.safety.get("mode") == str(IDLE_MODE) and self.safety.get("returning") == "False"),
            10.0, "mode 2 on the selector")

    def _while_rig_state_travels(self, action, timeout: float = 10.0):
        """`action()` (its result), asked again while the simulator refuses it for a selector state it has not
        heard yet: this session saw mode 2, the simulator gets the same message on its own way
        (a restarted simulator: once discovery has matched it with the selector)."""
        end = time.monotonic() + timeout
        while True:
            try:
                return action()
            except SessionError as exc:
                if time.monotonic() > end or not (NO_STATE in str(exc) or RIG_RUNS in str(exc)):
                    raise
            self._pause(0.2)

    def _reset_all_stop(self, expected: Sequence[StopCause]) -> None:
        code, cause = self.stop_code, self.safety.get("cause", "")
        if code not in expected:
            raise UnexpectedAllStop(cause, code)
        self.log(f"[{self.node.get_name()}] resetting the all-stop [{code.value}]: {cause}")
        self.resets.append((code, cause))
        for attempt in range(3):
            reply = self._call(self._sel_reset, contract.SELECTOR_RESET_SERVICE, 30.0)
            # 'samples are stale' right after a stall of the machine passes by itself: the
            # selector decides again a moment later (any other refusal stands)
            if reply.success or "stale" not in reply.message:
                break
            self._pause(0.3)
        if not reply.success:
            raise SessionError(f"selector refused the reset: {reply.message}")

    def start_trajectory(self, traj: Trajectory, reset: Sequence[StopCause] = ()) -> int:
        """Reset the rig to rest at the trajectory's start and start it (recording from then on);
        returns the run's start stamp [ns]. A trajectory still running (an earlier run that ended
        early) is stopped first. `reset`: the all-stop codes that may be reset (ensure_running)."""
        name = traj.name
        if self.rec.status is not None and self.rec.status.state == RUNNING:
            reply = self._call(self._stop, contract.REFERENCE_STOP_SERVICE, 30.0)
            if not reply.success:
                raise SessionError(f"reference refused to stop {self.rec.status.trajectory}: "
                                   f"{reply.message}")
        self.idle()  # the simulator moves the rig for the reset only while nothing drives it
        sim_values = {"initial.x": float(traj.start), "initial.p_l": float(self._load),
                      "initial.pattern": self._pattern}
        self._while_rig_state_travels(lambda: self._set(self._sim_params, SIM_NODE, sim_values, 30.0))
        self._set(self._ref_params, REFERENCE_NODE, {"trajectory": name}, 30.0)

        def reset_sim():
            reply = self._call(self._reset, contract.SIM_RESET_SERVICE, 30.0)
            if not reply.success:
                raise SessionError(f"simulator reset failed: {reply.message}")
            return reply.message
        held = HELD_AFTER_RESET in self._while_rig_state_travels(reset_sim)
        # A lockstep simulator that holds after the reset: no period passes until the selector
        # runs, so the trajectory is started first (its first point a fixed number of periods
        # after the reset) and mode 1 then starts the clock -- every run of it the same. Else
        # mode 1 first: in real time a trajectory started while the selector idles runs away
        # from a piston that stands.
        if not held:
            self.ensure_running(reset)
        self.rec = _Recorder(status=self.rec.status, controller=self.rec.controller,
                             controller_stamp=self.rec.controller_stamp)
        # Recording from before the start request: the run's first sample can arrive before the
        # reply does (run_trajectory keeps only the run's stamps).
        self.rec.recording = True
        # the reference node must see the reset rig before it accepts the start
        deadline = time.monotonic() + 30.0
        while True:
            reply = self._call(self._start, contract.REFERENCE_START_SERVICE, 30.0)
            if reply.success:
                break
            if time.monotonic() > deadline:
                raise SessionError(f"reference refused to start {name}: {reply.message}")
            self._pause(0.05)
        self.spin_until(lambda: self.rec.status is not None and self.rec.status.trajectory == name
                        and self.rec.status.state in (RUNNING, DONE), 30.0, f"{name} to start")
        if held:
            self.ensure_running(reset)
        return self.rec.status.start_ns

    def stop_trajectory(self) -> None:
        """Stop the running trajectory (the reference holds its present position)."""
        reply = self._call(self._stop, contract.REFERENCE_STOP_SERVICE, 30.0)
        if not reply.success:
            raise SessionError(f"reference refused to stop: {reply.message}")
        self.spin_until(lambda: self.rec.status is not None and self.rec.status.state != RUNNING,
                        10.0, "the reference to stop")
        self.rec.recording = False

    def run_trajectory(self, traj: Trajectory, timeout: float = 600.0,
                       gain_change: Optional[tuple[float, dict]] = None,
                       reset: Sequence[StopCause] = ()) -> TrackingRun:
        """Reset the rig to rest at the trajectory's start, run it, return its figures.

        `gain_change` = (t [s], {param: value}) sets controller parameters mid-run; `reset`: the
        all-stop codes a latched selector may be reset from before the run (ensure_running)."""
        name = traj.name
        wall0 = time.monotonic()
        start_ns = self.start_trajectory(traj, reset)
        end_ns = start_ns + int(round(traj.duration * NS_PER_S))
        pending = gain_change

        def finished() -> bool:
            nonlocal pending
            newest = self.rec.newest
            if pending is not None and newest >= start_ns + pending[0] * NS_PER_S:
                self._set(self.parameters_of(self.controller), self.controller,
                          pending[1], 30.0)
                pending = None
            if self.safety.get("stopped") == "True":
                raise AllStopDuringRun(name, self.safety.get("cause", ""), self.stop_code)
            st = self.rec.status
            if st is not None and (st.trajectory != name or st.start_ns != start_ns
                                   or st.state not in (RUNNING, DONE)):
                raise SessionError(f"the run of {name} was interrupted: reference status {st.text()}")
            # done, every sample of the run seen, and a controller report from after its end
            return (st is not None and st.state == DONE and st.start_ns == start_ns
                    and newest >= end_ns and self.rec.controller_stamp >= end_ns
                    and self.rec.controller.get("run_start_ns") == str(start_ns))
        self.spin_until(finished, timeout, f"{name} to finish")
        self.rec.recording = False
        diag = self.rec.controller
        try:
            return run_from_truth(traj, self.rec.truth, start_ns,
                                  max_u=float(diag.get("u_max_v", "nan")),
                                  faults=int(diag.get("run_faults", "0")),
                                  wall_s=time.monotonic() - wall0)
        except ValueError as exc:
            raise SessionError(str(exc)) from None
