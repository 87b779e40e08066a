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
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from hyd_io_bridge.selector import LATCHED, NOT_LATCHED, is_timing_cause
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.node_main import make_executor
from hyd_msgs_util.sample import GROUND_TRUTH_CHANNELS
from hyd_msgs_util.valve_modes import default_mode_table

from .reference_generator import ALREADY_RUNNING, DONE, NOT_RUNNING, RUNNING, Status
from .trajectories import Trajectory

SIM_NODE = "plant_sim"
REFERENCE_NODE = "reference"
CONTROLLER_NODE = "backstepping_controller"
SELECTOR_NODE = "selector"
WORKING_MODE = 1  # working cylinder forward: the mode the controller runs in


class SessionError(RuntimeError):
    """The graph did not do what was asked (the text says what and where)."""


class AllStopDuringRun(SessionError):
    """A run cut by an all-stop; `cause` is the selector's."""

    def __init__(self, name: str, cause: str):
        super().__init__(f"all-stop during {name}: {cause}")
        self.cause = cause

    @property
    def timing(self) -> bool:
        """Tripped by a watchdog or the sample timeout -- what a stall of the machine trips --
        not by a pressure, an end switch, a bad value or a request."""
        return is_timing_cause(self.cause)


@dataclass
class TrajectoryResult:
    name: str
    t: np.ndarray          # s from the start
    x_ref: np.ndarray      # m
    x_true: np.ndarray     # m
    max_u: float           # V, from the controller's diagnostics
    wall_s: float
    faults: int = 0        # controller faults during the run
    missing: int = 0       # samples of the run whose ground truth never arrived

    @property
    def error(self) -> np.ndarray:
        return self.x_true - self.x_ref

    @property
    def max_error(self) -> float:
        return float(np.abs(self.error).max())

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.error ** 2)))

    def line(self) -> str:
        return (f"{self.name:<16} max |e| {self.max_error * 1e6:7.1f} um   RMS {self.rms_error * 1e6:6.1f} um"
                f"   max |u| {self.max_u:5.2f} V   ({self.t[-1]:.1f} s rig time, {len(self.t)} samples, "
                f"{self.wall_s:.1f} s wall, {self.faults} controller faults"
                + (f", {self.missing} samples without ground truth)" if self.missing else ")"))


@dataclass
class _Recorder:
    truth: dict[int, float] = field(default_factory=dict)
    newest: int = -1  # newest truth stamp seen [ns]
    status: Optional[Status] = None
    recording: bool = False
    controller: dict[str, str] = field(default_factory=dict)  # latest diagnostics values
    controller_stamp: int = -1


class RigSession:
    """Operator-side access to a running graph (simulator, reference, controller)."""

    def __init__(self, name: str = "rig_session", controller: str = CONTROLLER_NODE):
        """`controller`: the node name of the position controller in the graph (the backstepping
        controller, or the PID baseline `pid_controller`)."""
        self.controller = controller
        self.node = Node(name)
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.rec = _Recorder()
        n = self.node
        # Batches of 20 samples, reliable (5 s deep): an evaluator that falls behind for a
        # moment still gets every sample (TrajectoryResult.missing counts any that did not come).
        n.create_subscription(JointTrajectory, contract.GROUND_TRUTH.name, self._on_truth,
                              contract.GROUND_TRUTH.qos, raw=True)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, self._on_diag,
                              contract.DIAGNOSTICS.qos)
        n.create_subscription(String, contract.REFERENCE_STATUS.name, self._on_status,
                              contract.REFERENCE_STATUS.qos)
        n.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                              contract.SAFETY_STATE.qos)
        self._sim_params = AsyncParameterClient(n, SIM_NODE)
        self._ref_params = AsyncParameterClient(n, REFERENCE_NODE)
        self._sel_params = AsyncParameterClient(n, SELECTOR_NODE)
        self._reset = n.create_client(Trigger, contract.SIM_RESET_SERVICE)
        self._start = n.create_client(Trigger, contract.REFERENCE_START_SERVICE)
        self._stop = n.create_client(Trigger, contract.REFERENCE_STOP_SERVICE)
        self._sel_reset = n.create_client(Trigger, contract.SELECTOR_RESET_SERVICE)
        self._sel_mode = n.create_client(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=WORKING_MODE))
        self.safety: dict[str, str] = {}
        self._heard: Optional[int] = None  # controller commands the selector received (its report)

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()

    def spin_until(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise SessionError(f"timed out after {timeout:g} s waiting for {what}")
            for _ in range(50 if self.rec.recording else 1):  # drain a burst, then check again
                self.executor.spin_once(timeout_sec=0.01)

    def _wait(self, future, timeout: float, what: str):
        self.spin_until(future.done, timeout, what)
        return future.result()

    def _retrying(self, send, timeout: float, what: str):
        """`send()` -> Future, waited for; sent again if no reply comes within a third of
        `timeout`. A reply has been seen to go missing on this machine under full load -- a retry,
        as an operator would, rather than a failed session. Setting a value or selecting a mode
        is idempotent; a start, stop or reset answers its repeat with a refusal (`_call`)."""
        attempts = 3
        for attempt in range(attempts):
            future = send()
            try:
                return self._wait(future, timeout / attempts, what)
            except SessionError:
                if attempt == attempts - 1:
                    raise SessionError(f"no reply to {what} in {attempts} attempts "
                                       f"({timeout:g} s)") from None

    def _set(self, client: AsyncParameterClient, node: str, values: dict, timeout: float) -> None:
        self.spin_until(client.services_are_ready, timeout, f"parameter services of {node}")
        res = self._retrying(
            lambda: client.set_parameters([Parameter(k, value=v) for k, v in values.items()]),
            timeout, f"set_parameters on {node}")
        for (k, _), r in zip(values.items(), res.results):
            if not r.successful:
                raise SessionError(f"{node} refused {k}: {r.reason}")

    def _call(self, client, name: str, timeout: float, done_if_resent: str = "") -> Trigger.Response:
        """Call a Trigger service (see `_retrying`). Not every one is idempotent: `done_if_resent`
        is the refusal that, answering a request sent again, means the first one got through and
        only its reply was lost (a start refused as 'already running') -- taken as success."""
        self.spin_until(client.service_is_ready, timeout, f"service {name}")
        sent = []

        def send():
            sent.append(name)
            return client.call_async(Trigger.Request())
        reply = self._retrying(send, timeout, f"reply of {name}")
        if (not reply.success and done_if_resent and len(sent) > 1
                and done_if_resent in reply.message):
            return Trigger.Response(success=True,
                                    message=f"{reply.message} (the first request's reply was lost)")
        return reply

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

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:  # taken also when not recording: wait_for_graph looks for it
            if st.name.startswith("selector:"):
                self._heard = int(diagnostics.values_of(st).get("controller_commands", -1))
            if st.name.startswith(self.controller + ":"):
                self.rec.controller = diagnostics.values_of(st)
                self.rec.controller_stamp = messages.ns_from_time(msg.header.stamp)

    def _on_status(self, msg: String) -> None:
        try:
            self.rec.status = Status.parse(msg.data)
        except ValueError:
            pass

    # ------------------------------------------------------------------ operations
    def wait_for_graph(self, timeout: float = 60.0) -> None:
        """Until the simulator, the selector, the reference node and the controller all answer
        (parameter services up, a first controller report) and hear each other (the selector the
        controller, the controller the reference node): a run must not start without them."""
        for client, node in ((self._sim_params, SIM_NODE), (self._sel_params, SELECTOR_NODE),
                             (self._ref_params, REFERENCE_NODE),
                             (AsyncParameterClient(self.node, self.controller), self.controller)):
            self.spin_until(client.services_are_ready, timeout, f"{node} to come up")
        self.spin_until(lambda: bool(self.rec.controller), timeout, "a controller report")
        self.spin_until(lambda: bool(self.safety), timeout, "the selector's safety state")
        # Up is not connected: until the selector has discovered the controller's publisher it
        # hears nothing, and in automatic operation its watchdog trips (seen after a controller
        # change under load, in the middle of the next run). Wait until its count of controller
        # commands grows from its latest report on (a controller that stopped before this one
        # started adds nothing to it any more).
        self.spin_until(lambda: self._heard is not None, timeout, "a selector report")
        mark = self._heard
        self.spin_until(lambda: self._heard > mark, timeout, f"the selector to hear {self.controller}")
        # likewise the controller and the reference node: a controller that has not discovered
        # the reference node's publisher answers 0 V for want of points (seen: a PID controller
        # and a reference node started together faulted on the first 150 samples of the run)
        self.spin_until(lambda: self.rec.controller.get("fault") == "", timeout,
                        f"{self.controller} answering with references (no fault in its report)")

    def wait_for_nodes(self, nodes: Sequence[str], timeout: float = 60.0) -> None:
        """Until these nodes' parameter services answer, and the selector's safety state is in."""
        for node in nodes:
            client = AsyncParameterClient(self.node, node)
            self.spin_until(client.services_are_ready, timeout, f"{node} to come up")
        self.spin_until(lambda: bool(self.safety), timeout, "the selector's safety state")

    def wait_for_recorder(self, topics: Sequence[str], timeout: float = 30.0) -> None:
        """Until the recorder's diagnostics show messages received on each of `topics`: what is
        published before it has discovered a publisher is not in the bag."""
        seen: dict = {}

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if st.name.startswith("recorder:"):
                    seen.update(diagnostics.values_of(st))
        sub = self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, on_diag,
                                            contract.DIAGNOSTICS.qos)
        try:
            self.spin_until(lambda: all(int(seen.get(f"{t} received", "0")) > 0 for t in topics),
                            timeout, "the recorder to receive " + ", ".join(topics))
        finally:
            self.node.destroy_subscription(sub)

    def run_identification(self, timeout: float = 900.0, progress=print) -> dict:
        """Start the relay identification sweep and wait for its result (the parsed YAML of
        /hyd/identification/result); `progress(text)` sees every progress message. SessionError if
        it cannot start; an aborted sweep returns its result with state 'aborted'."""
        import yaml
        from . import identification_node as ident
        got: dict = {}
        seen: list[str] = []
        sub_r = self.node.create_subscription(String, ident.RESULT_TOPIC,
                                              lambda m: got.__setitem__("text", m.data), ident.LATCHED)
        sub_p = self.node.create_subscription(
            String, ident.PROGRESS_TOPIC, lambda m: (seen.append(m.data), progress(m.data)),
            ident.LATCHED)
        start = self.node.create_client(Trigger, ident.START_SERVICE)
        try:
            self._pause(0.2)  # a latched result of an earlier sweep arrives first: drop it
            got.clear()
            reply = self._call(start, ident.START_SERVICE, 30.0, done_if_resent=ident.SWEEP_RUNNING)
            if not reply.success:
                raise SessionError(f"identification refused to start: {reply.message}")
            self.spin_until(lambda: "text" in got, timeout, "the identification result")
            return yaml.safe_load(got["text"])
        finally:
            self.node.destroy_subscription(sub_r)
            self.node.destroy_subscription(sub_p)
            self.node.destroy_client(start)

    def prepare_rig(self, load_pressure: float) -> None:
        """Load pressure on the selector, any start-up all-stop reset, mode 1 (working cylinder
        forward) selected -- through the selector, the only path to the valves."""
        self._load = float(load_pressure)
        self._pattern = list(default_mode_table().mode(WORKING_MODE).pattern)
        self._set(self._sel_params, SELECTOR_NODE, {"load_pressure": self._load}, 30.0)
        self.ensure_running()

    def ensure_running(self) -> None:
        """Reset a latched all-stop (if any) and select the working mode; SessionError if refused."""
        for attempt in range(2):
            if self.safety.get("stopped") == "True":
                self._reset_all_stop()
            reply = self._call(self._sel_mode, contract.SELECTOR_MODE_SERVICE.format(n=WORKING_MODE),
                               30.0)
            if reply.success:
                break
            if attempt == 0 and LATCHED in reply.message:
                # a trip an instant ago, its state message not here yet: wait for it, reset
                self.spin_until(lambda: self.safety.get("stopped") == "True", 10.0,
                                "the selector's all-stop state")
                continue
            raise SessionError(f"selector refused mode {WORKING_MODE}: {reply.message}")
        self.spin_until(lambda: self.safety.get("mode") == str(WORKING_MODE)
                        and self.safety.get("stopped") == "False", 10.0, "mode 1 on the selector")

    def _reset_all_stop(self) -> None:
        for attempt in range(3):
            reply = self._call(self._sel_reset, contract.SELECTOR_RESET_SERVICE, 30.0,
                               done_if_resent=NOT_LATCHED)
            # 'samples are stale' right after a stall of the machine passes by itself: the
            # selector decides again a moment later (any other refusal stands)
            if reply.success or "stale" not in reply.message:
                break
            self._pause(0.3)
        if not reply.success:
            raise SessionError(f"selector refused the reset: {reply.message}")

    def start_trajectory(self, traj: Trajectory) -> int:
        """Reset the rig to rest at the trajectory's start and start it (recording from then on);
        returns the run's start stamp [ns]. A trajectory still running (an earlier run that ended
        early) is stopped first."""
        name = traj.name
        if self.rec.status is not None and self.rec.status.state == RUNNING:
            reply = self._call(self._stop, contract.REFERENCE_STOP_SERVICE, 30.0,
                               done_if_resent=NOT_RUNNING)
            if not reply.success:
                raise SessionError(f"reference refused to stop {self.rec.status.trajectory}: "
                                   f"{reply.message}")
        self._set(self._sim_params, SIM_NODE, {"initial.x": float(traj.start),
                                              "initial.p_l": float(self._load),
                                              "initial.pattern": self._pattern}, 30.0)
        self._set(self._ref_params, REFERENCE_NODE, {"trajectory": name}, 30.0)
        reply = self._call(self._reset, contract.SIM_RESET_SERVICE, 30.0)
        if not reply.success:
            raise SessionError(f"simulator reset failed: {reply.message}")
        self.ensure_running()
        self.rec = _Recorder(status=self.rec.status, controller=self.rec.controller,
                             controller_stamp=self.rec.controller_stamp)
        # Recording from before the start request: the run's first sample can arrive before the
        # reply does (run_trajectory keeps only the run's stamps).
        self.rec.recording = True
        # the reference node must see the reset rig before it accepts the start
        deadline = time.monotonic() + 30.0
        while True:
            reply = self._call(self._start, contract.REFERENCE_START_SERVICE, 30.0,
                               done_if_resent=ALREADY_RUNNING)
            if reply.success:
                break
            if time.monotonic() > deadline:
                raise SessionError(f"reference refused to start {name}: {reply.message}")
            self._pause(0.05)
        self.spin_until(lambda: self.rec.status is not None and self.rec.status.trajectory == name
                        and self.rec.status.state in (RUNNING, DONE), 30.0, f"{name} to start")
        return self.rec.status.start_ns

    def stop_trajectory(self) -> None:
        """Stop the running trajectory (the reference holds its present position)."""
        reply = self._call(self._stop, contract.REFERENCE_STOP_SERVICE, 30.0,
                           done_if_resent=NOT_RUNNING)
        if not reply.success:
            raise SessionError(f"reference refused to stop: {reply.message}")
        self.spin_until(lambda: self.rec.status is not None and self.rec.status.state != RUNNING,
                        10.0, "the reference to stop")
        self.rec.recording = False

    def run_trajectory(self, traj: Trajectory, timeout: float = 600.0,
                       gain_change: Optional[tuple[float, dict]] = None) -> TrajectoryResult:
        """Reset the rig to rest at the trajectory's start, run it, return its figures.

        `gain_change` = (t [s], {param: value}) sets controller parameters mid-run."""
        name = traj.name
        wall0 = time.monotonic()
        start_ns = self.start_trajectory(traj)
        end_ns = start_ns + int(round(traj.duration * 1e9))
        pending = gain_change

        def finished() -> bool:
            nonlocal pending
            newest = self.rec.newest
            if pending is not None and newest >= start_ns + pending[0] * 1e9:
                self._set(AsyncParameterClient(self.node, self.controller), self.controller,
                          pending[1], 30.0)
                pending = None
            if self.safety.get("stopped") == "True":
                raise AllStopDuringRun(name, self.safety.get("cause", ""))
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
        stamps = sorted(s for s in self.rec.truth if start_ns <= s <= end_ns)
        if len(stamps) < 2:
            raise SessionError(f"{len(stamps) or 'no'} samples of {name} were recorded")
        t = (np.array(stamps) - start_ns) * 1e-9
        # the run's samples lie on the rig's grid: a gap in the stamps is truth that never came
        spacing = np.median(np.diff(stamps))
        missing = int(round((end_ns - start_ns) / spacing)) + 1 - len(stamps)
        x_true = np.array([self.rec.truth[s] for s in stamps])
        x_ref = np.array([traj.at(ti)[0] for ti in t])
        diag = self.rec.controller
        faults = int(diag.get("run_faults", "0"))
        return TrajectoryResult(name, t, x_ref, x_true, float(diag.get("u_max_v", "nan")),
                                time.monotonic() - wall0, faults, missing)

    def _pause(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)


def plot_result(result: TrajectoryResult, path) -> None:
    """Reference and position, error, and command of one run as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(result.t, result.x_ref * 1e3, label="reference x_d")
    ax[0].plot(result.t, result.x_true * 1e3, "--", label="position x (true)")
    ax[0].set_ylabel("mm")
    ax[0].legend(loc="best")
    ax[0].set_title(f"{result.name}: max |e| {result.max_error * 1e6:.1f} um, RMS "
                    f"{result.rms_error * 1e6:.1f} um, max |u| {result.max_u:.2f} V")
    ax[1].plot(result.t, result.error * 1e6)
    ax[1].axhline(100, color="r", lw=0.8, ls=":")
    ax[1].axhline(-100, color="r", lw=0.8, ls=":", label="0.1 mm requirement")
    ax[1].set_ylabel("x - x_d [um]")
    ax[1].legend(loc="best")
    ax[2].plot(result.t, (result.x_true - result.x_true[0]) * 1e3, lw=0.8)
    ax[2].set_ylabel("x - x(0) [mm]")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
