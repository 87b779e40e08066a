"""ROS node `backstepping_controller`: the rig's position controller.

    ros2 run hyd_backstepping controller [--ros-args -p use_sim_time:=true]

For every measured sample it takes the reference point of the same stamp (the reference node sends
them in chunks, 0.2 s ahead), runs the backstepping law and publishes the pump voltage on
/hyd/control/pump_voltage, stamped with the sample's stamp (and, for the observers, the same
commands in batches on /hyd/control/pump_voltage/batch). Safe states:
- a sample older than `stale_after_s` (by this node's clock), or no sample for that long, gives
  0 V and a fault on /diagnostics;
- no reference for a sample within `reference_timeout_s`: the newest reference is carried forward
  by its derivatives if it is at most `reference_max_age_s` old, else 0 V and a fault;
- a non-finite state or output gives 0 V and a fault (the control core guards this).
A stamp earlier than the last one (simulator reset) restarts the observers.
Gains `gains.*` (k1..k5, rho1..rho5, kf3..kf5) are live parameters: a change ramps in over
`gain_ramp_s`, so the output does not jump. Diagnostics (1 Hz) carry the tracking error
x_c - x_d (running max and RMS since the last trajectory start) and the fault state.
"""
from __future__ import annotations

import time
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import LOOP_CONFIG, RATE_DEF, REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.sample_clock import clock_restarted
from hyd_msgs_util.series_publisher import SeriesPublisher
from hyd_plant_sim.model_params import model_param_defs
from hyd_plant_sim.rig_params import from_mapping

from .backstepping import (CONTROLLER_NODE_NAME, GAIN_NAMES, BacksteppingController, ObserverSettings,
                           gains_from_mapping)
from .estimators import VELOCITY_SOURCES
from .reference_generator import DONE, RUNNING, Status
from .tracking import ReferenceBuffer, TrackingStats

NODE_NAME = CONTROLLER_NODE_NAME
REFERENCE_WAIT_WALL_S = 0.3
"""A sample waits at most this long (wall time) for its reference, also in lockstep; shorter than
the selector's wall watchdog, so a missing reference ends in this node's 0 V, not in an all-stop."""
RESTART_HORIZON_NS = 1_000_000_000
"""After a clock restart, references up to this far ahead of the new clock are kept."""
AWAIT_STREAM_NS = 500_000_000
"""After a clock restart, the reference node's new stream is awaited this long (of the new
clock, or of wall time) at most; then its points count again whatever stream they continue (ReferenceBuffer)."""
CONFIG_FILES = ("rig_model.yaml", LOOP_CONFIG, REALTIME_CONFIG, "controller.yaml")

_GAIN_DOC = {
    "k1": ("position error gain", "1/s", 1e-3, 1e4), "k2": ("velocity error gain", "1/s", 1e-3, 1e6),
    "k3": ("force error gain", "1/s", 1e-9, 1e5), "k4": ("swashplate error gain", "1/s", 1e-3, 1e5),
    "k5": ("swashplate rate error gain", "1/s", 1e-3, 1e5),
    "kf3": ("eq. (51) low-pass constant of x3d' (larger filters less)", "1/s", 1.0, 1000.0),
    "kf4": ("eq. (51) low-pass constant of x4d'", "1/s", 1.0, 1000.0),
    "kf5": ("eq. (51) low-pass constant of x5d'", "1/s", 1.0, 1000.0),
}
GAIN_DEFS = tuple(
    ParamDef(f"gains.{n}", *_GAIN_DOC[n]) if n in _GAIN_DOC else
    ParamDef(f"gains.{n}", f"Lyapunov weight {n} (only the ratios rho_i/rho_i+1 matter)", "",
             1e-30, 1e30)
    for n in GAIN_NAMES)

COMMON_DEFS = (
    RATE_DEF,
    ParamDef("stale_after_s", "a sample older than this, or none for this long: 0 V and a fault",
             "s", 1e-3, 10.0),
    ParamDef("reference_timeout_s", "how long a sample waits for its reference", "s", 1e-4, 1.0),
    ParamDef("reference_max_age_s", "carry the last reference forward at most this far", "s",
             0.0, 0.1),
    *REALTIME_DEFS,
)
"""Parameters every tracking controller node has (the safe-state machinery; control_loop.yaml)."""

PARAM_DEFS = (
    *GAIN_DEFS,
    ParamDef("gain_ramp_s", "gain changes ramp in over this time", "s", 0.0, 10.0),
    *COMMON_DEFS,
    ParamDef("observer.velocity_source", "velocity estimate", read_only=True, kind=str,
             choices=VELOCITY_SOURCES),
    ParamDef("observer.bandwidth", "motion observer position pole", "rad/s", 0.1, 500.0, read_only=True),
    ParamDef("observer.bias_bandwidth", "motion observer velocity-bias pole (0: none)", "rad/s",
             0.0, 500.0, read_only=True),
    ParamDef("observer.derivative_k", "eq. (51) constant of the 'derivative' velocity source", "1/s",
             1.0, 1000.0, read_only=True),
    ParamDef("observer.alpha_noise", "z_act noise the pump observer assumes", "m", 1e-9, 1e-3,
             read_only=True),
    ParamDef("observer.input_noise", "pump input uncertainty the pump observer assumes", "V",
             1e-4, 10.0, read_only=True),
    ParamDef("observer.p_b_source", "p_B from the sensor or from the eq. (9) model", read_only=True,
             kind=str, choices=("measured", "model")),
)


class ControllerNode(Node):
    """The tracking-controller shell: samples paired with references, safe states, diagnostics.
    Subclasses (the PID baseline) replace the law through the class attributes and `_make_law`."""

    NODE_NAME = NODE_NAME
    PARAM_DEFS: tuple = ()      # set below: model parameters + PARAM_DEFS
    CONFIG_FILES = CONFIG_FILES
    LABEL = "position control"

    def __init__(self, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process
        super().__init__(self.NODE_NAME, **node_options)
        self.params = ParameterBinder(self, self.PARAM_DEFS, self.CONFIG_FILES,
                                      validate=self._validate, on_change=self._on_change)
        v = self.params.values
        self.period_ns = int(round(1e9 / v["rate_hz"]))
        self.ctrl = self._make_law(v)
        self.refs = ReferenceBuffer(self.period_ns)
        self._refs_seq = 0  # refs.seq when the last sample came (see ReferenceBuffer.restart_clock)
        self.stats = TrackingStats()
        self.pub_u = self.create_publisher(JointState, contract.CONTROL_COMMAND.name,
                                           contract.CONTROL_COMMAND.qos)
        self.u_batch = SeriesPublisher(self, contract.CONTROL_COMMAND_BATCH, [contract.PUMP_CHANNEL],
                                       self.period_ns)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_subscription(JointState, contract.SAMPLE.name, self._on_sample,
                                 contract.NEWEST_SAMPLE_QOS, raw=True)
        self.create_subscription(JointTrajectory, contract.REFERENCE.name, self._on_reference,
                                 contract.REFERENCE.qos, raw=True)
        self.create_subscription(String, contract.REFERENCE_STATUS.name, self._on_status,
                                 contract.REFERENCE_STATUS.qos)
        # watchdogs run on the steady clock: they must fire even if the (simulated) clock stops
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # 100 Hz: in real time the next sample resolves a waiting one anyway; this timer ends
        # the wait in lockstep and notices samples that stopped (a 500 Hz timer cost the
        # loop's core a few per cent)
        self.create_timer(0.01, self._watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._pending = None            # (sample, wall time it arrived) waiting for its reference
        self._restarted_wall_ns = 0     # steady clock [ns] at the last clock restart
        self._last_stamp: int | None = None
        self._last_arrival: int | None = None  # node-clock time the last sample arrived [ns]
        self._last_sent: tuple[int, float] | None = None  # (stamp, u) of the last command
        self._last_sample = None  # a re-sent sample equals it; a restarted rig's sample does not
        self._fault = "no sample yet"
        self._fault_count = 0
        self._run_faults = 0  # faults since the last trajectory start
        self._extrapolated = 0
        self._saturated = 0
        self._bad_inputs = 0
        self._commands = 0
        self._trajectory = ""
        self._run: tuple[str, int] = ("", -1)
        self.get_logger().info(self._describe(v))

    # ------------------------------------------------------------------ the law (subclasses)
    def _make_law(self, v: Mapping[str, Any]):
        self.prm = from_mapping(v)
        obs = ObserverSettings(
            velocity_source=v["observer.velocity_source"], bandwidth=v["observer.bandwidth"],
            bias_bandwidth=v["observer.bias_bandwidth"], derivative_k=v["observer.derivative_k"],
            alpha_noise=v["observer.alpha_noise"], input_noise=v["observer.input_noise"],
            p_b_source=v["observer.p_b_source"])
        return BacksteppingController(self.prm, gains_from_mapping(v), self.period_ns * 1e-9, obs)

    def _describe(self, v: Mapping[str, Any]) -> str:
        return (f"backstepping controller up: {v['rate_hz']:g} Hz, velocity from "
                f"{v['observer.velocity_source']}, k1={v['gains.k1']:g} k2={v['gains.k2']:g} "
                f"k3={v['gains.k3']:g}")

    def _gain_values(self) -> dict[str, float]:
        return {f"gain_{n}": getattr(self.ctrl.gains, n) for n in ("k1", "k2", "k3", "k4", "k5")}

    def _validate(self, v: Mapping[str, Any]) -> str:
        return _validate(v)

    # ------------------------------------------------------------------ parameters
    def _on_change(self, changed: dict[str, Any]) -> None:
        if any(k.startswith("gains.") for k in changed):
            self.ctrl.set_gains(gains_from_mapping(self.params.values), self.params["gain_ramp_s"])

    # ------------------------------------------------------------------ inputs
    def _on_reference(self, data: bytes) -> None:
        try:
            points = messages.reference_chunk_from_bytes(data)
        except messages.MessageError as exc:
            self._bad_inputs += 1
            self.get_logger().warning(f"ignoring reference chunk: {exc}", throttle_duration_sec=1.0)
            return
        for stamp, point in points:
            self.refs.add(stamp, point)
        if self._pending is not None:
            point = self.refs.exact(self._pending[0].stamp_ns)
            if point is not None:
                sample, _ = self._pending
                self._pending = None
                self._control(sample, point)

    def _on_status(self, msg: String) -> None:
        try:
            st = Status.parse(msg.data)
        except ValueError:
            return
        if st.state == RUNNING and (st.trajectory, st.start_ns) != self._run:
            self._run = (st.trajectory, st.start_ns)
            self.stats.reset()  # the statistics cover one trajectory run (and the hold after it)
            self._run_faults = 0
        self._trajectory = st.trajectory if st.state in (RUNNING, DONE) else ""

    def _on_sample(self, data: bytes) -> None:
        try:
            s = messages.sample_from_bytes(data)
        except messages.MessageError as exc:
            self._bad_inputs += 1
            self.get_logger().warning(f"ignoring sample: {exc}", throttle_duration_sec=1.0)
            return
        self._last_arrival = self.get_clock().now().nanoseconds
        if self._last_stamp is not None:
            if s.stamp_ns == self._last_stamp and s == self._last_sample:
                # a re-sent sample (lockstep: the answer may have been lost): answer it again,
                # the same way, without running the law twice
                if self._last_sent is not None and self._last_sent[0] == s.stamp_ns:
                    self.pub_u.publish(messages.pump_voltage_bytes(self._last_sent[1], s.stamp_ns))
                else:
                    self.get_logger().warning(
                        f"sample {s.stamp_ns} again, not answered yet (pending: "
                        f"{self._pending is not None})", throttle_duration_sec=1.0)
                return
            if clock_restarted(self._last_stamp, self._last_sample.values(), s.stamp_ns,
                               s.values(), self.period_ns):
                # the rig's clock restarted or changed phase (a simulator reset): the references
                # held for the old clock are worthless, the observers start again
                self.get_logger().info("sample clock restarted (simulator reset): observers restart")
                self.ctrl.reset()
                # The points held are the old clock's, unless the reference node saw the new
                # clock first and began a new stream of points since the last sample.
                self.refs.restart_clock(s.stamp_ns, RESTART_HORIZON_NS, self._refs_seq)
                self._restarted_wall_ns = time.monotonic_ns()
                self._pending = None
        self._last_stamp = s.stamp_ns
        self._last_sample = s
        self._refs_seq = self.refs.seq
        if self.refs.give_up_waiting(s.stamp_ns, AWAIT_STREAM_NS,
                                     time.monotonic_ns() - self._restarted_wall_ns):
            self.get_logger().warning(
                f"the reference node began no new stream {AWAIT_STREAM_NS * 1e-6:.0f} ms after the "
                f"clock restarted ({self.refs.ignored} points ignored): its points count again")
        age = self.get_clock().now().nanoseconds - s.stamp_ns
        if age > self.params["stale_after_s"] * 1e9:
            self._safe(s.stamp_ns, f"stale sample ({age * 1e-6:.1f} ms old)")
            return
        if self._pending is not None:
            self._resolve_pending()  # never drop a sample unanswered
        point = self.refs.exact(s.stamp_ns)
        if point is None and self.refs.newest() is not None and self.refs.newest() > s.stamp_ns:
            # points for later stamps are here, the one for this stamp is not: it will not come
            point = self._nearest(s)
            if point is None:
                return
        if point is None:
            self._pending = (s, time.monotonic())  # the reference node is behind: wait a little
            return
        self._control(s, point)

    def _nearest(self, s):
        """The nearest reference carried to the sample's stamp, or None after a 0 V answer."""
        point = self.refs.extrapolated(s.stamp_ns, int(self.params["reference_max_age_s"] * 1e9))
        if point is None:
            newest = self.refs.newest()
            why = ("awaiting the reference node's points for the restarted clock"
                   if self.refs.awaiting_stream else
                   "no points" if newest is None else
                   f"newest point {(newest - s.stamp_ns) * 1e-6:+.0f} ms from it")
            self._safe(s.stamp_ns, f"no reference for the sample ({why})")
        else:
            self._extrapolated += 1
        return point

    def _resolve_pending(self) -> None:
        s, _ = self._pending
        self._pending = None
        point = self._nearest(s)
        if point is not None:
            self._control(s, point)

    def _watchdog(self) -> None:
        # Ages are judged on this node's clock: the wall clock in real time, the simulated clock
        # under use_sim_time -- in lockstep no rig time passes while the graph waits, so nothing
        # goes stale then. Only a reference that stays away for REFERENCE_WAIT_WALL_S of wall
        # time (its node is gone) ends the wait there.
        now = self.get_clock().now().nanoseconds
        if self._pending is not None:
            s, wall = self._pending
            if (now - s.stamp_ns > self.params["reference_timeout_s"] * 1e9
                    or time.monotonic() - wall > REFERENCE_WAIT_WALL_S):
                self._resolve_pending()
        if (self._last_arrival is not None and not self._fault.startswith("no sample")
                and now - self._last_arrival > self.params["stale_after_s"] * 1e9):
            # samples stopped coming: 0 V, stamped with the last sample, so that it can never
            # count as the answer to a new one
            self._safe(self._last_stamp, f"no sample for {(now - self._last_arrival) * 1e-6:.0f} ms")
        self.u_batch.poll()

    # ------------------------------------------------------------------ output
    def _control(self, s, point) -> None:
        out = self.ctrl.update(s, point)
        if out.fault:
            self._safe(s.stamp_ns, out.fault)
            return
        self._fault = ""
        self._saturated += out.saturated
        self.stats.add(s.x - point[0], out.u)
        self._send(out.u, s.stamp_ns)

    def _safe(self, stamp_ns: int, reason: str) -> None:
        # logged when the kind of fault changes (what precedes the details in brackets): a log
        # call costs the loop tens of microseconds even when throttled
        if reason.split(" (")[0] != self._fault.split(" (")[0]:
            self.get_logger().error(f"fault: {reason}: 0 V", throttle_duration_sec=1.0)
        self._fault = reason
        self._fault_count += 1
        self._run_faults += 1
        self.ctrl.u = 0.0
        self._send(0.0, stamp_ns)

    def _send(self, u: float, stamp_ns: int) -> None:
        self._commands += 1
        self._last_sent = (stamp_ns, u)
        self.pub_u.publish(messages.pump_voltage_bytes(u, stamp_ns))
        self.u_batch.add(stamp_ns, (u,))

    def _publish_diagnostics(self) -> None:
        level = diagnostics.ERROR if self._fault else diagnostics.OK
        message = f"fault: {self._fault}" if self._fault else (
            f"tracking {self._trajectory or '(hold)'}: max |e| {self.stats.max_abs * 1e6:.1f} um")
        values = {
            "trajectory": self._trajectory, "fault": self._fault, "faults": self._fault_count,
            "run_start_ns": self._run[1], "run_faults": self._run_faults,
            "error_max_m": self.stats.max_abs, "error_rms_m": self.stats.rms,
            "error_samples": self.stats.n, "u_max_v": self.stats.max_u,
            "saturated_samples": self._saturated, "references_extrapolated": self._extrapolated,
            "commands": self._commands, "bad_inputs": self._bad_inputs,
            **self._gain_values(),
        }
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{self.NODE_NAME}: {self.LABEL}", level, message, values)))


ControllerNode.PARAM_DEFS = (*model_param_defs(), *PARAM_DEFS)


def _validate(v: Mapping[str, Any]) -> str:
    period = 1.0 / v["rate_hz"]
    for n in ("kf3", "kf4", "kf5"):
        if v[f"gains.{n}"] * period > 1.0:
            return (f"gains.{n} = {v[f'gains.{n}']:g} 1/s exceeds 1/T = {1 / period:g} 1/s: "
                    f"eq. (51) needs a = k T <= 1")
    return ""


def main(args=None) -> int:
    return run_node(ControllerNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
