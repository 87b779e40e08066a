"""The one ROS shell of every node that answers each sample with a pump command: the backstepping
controller, the PID baseline and the relay identification.

`PumpCommandNode` owns the ROS side once -- the sample (and, for a law that follows one, the
reference and its status) subscriptions, the pump-command publisher and its batches, the 100 Hz
watchdog and the 1 Hz diagnostics on the steady clock, the parameters through ParameterBinder --
and hands every decision to control/loop.py's `PumpCommandLoop`. What differs between the nodes
comes in as a `PumpCommandRole` object (composition): the node name, the parameters and their
config files, the law it builds, its diagnostics, and whatever else it adds on the node (services,
topics). The role builds its law after the parameters are declared and before changes reach it
(`on_change` is connected once the law exists), so a role may set parameters while it builds.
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

from hyd_msgs_util import contract, diagnostics, messages, realtime
from hyd_msgs_util.loop_params import RATE_DEF, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.series_publisher import SeriesPublisher
from hyd_msgs_util.units import NS_PER_S

from hyd_backstepping.control.loop import (AWAIT_STREAM_NS, Answer, LoopEvents, LoopSettings, PumpCommandLoop,
                                             PumpLaw)
from hyd_backstepping.reference.generator import Status

TRACKING_DEFS = (
    RATE_DEF,
    ParamDef("stale_after_s", "a sample older than this, or none for this long: 0 V and a fault",
             "s", 1e-3, 10.0),
    ParamDef("reference_timeout_s", "how long a sample waits for its reference", "s", 1e-4, 1.0),
    ParamDef("reference_max_age_s", "carry the last reference forward at most this far", "s",
             0.0, 0.1),
    *REALTIME_DEFS,
)
"""Parameters every tracking controller node has (the safe-state machinery; control_loop.yaml)."""


class PumpCommandRole:
    """What one pump-command node brings to the shell. The defaults suit a tracking controller;
    a role overrides what it needs."""

    node_name: str = ""
    label: str = ""
    param_defs: tuple = ()
    config_files: tuple = ()
    follows_reference = True
    answer_silence = True
    """Answer 0 V when samples stop (LoopSettings.answer_silence)."""

    def validate(self, values: Mapping[str, Any]) -> str:
        """'' or why these parameter values are refused."""
        return ""

    def build(self, node: "PumpCommandNode") -> PumpLaw:
        """The law, from `node.params` (it may set parameters first), and the role's own ROS
        parts on `node`."""
        raise NotImplementedError

    def on_change(self, changed: dict[str, Any]) -> None:
        """Accepted parameter changes (name -> value), after the law was built."""

    def describe(self) -> str:
        """The start-up log line."""
        return f"{self.node_name} up"

    def report(self, loop: PumpCommandLoop) -> tuple[int, str, dict[str, Any]]:
        """Diagnostics: (level, message, values)."""
        return tracking_report(loop, {})

    def answered(self, answer: Answer) -> None:
        """After a (new) answer went out."""

    def bad_sample(self, reason: str) -> None:
        """A malformed sample came (it is ignored)."""


def tracking_report(loop: PumpCommandLoop, extra: Mapping[str, Any]) -> tuple[int, str, dict]:
    """A tracking controller's diagnostics (experiments/session.py reads these keys)."""
    level = diagnostics.ERROR if loop.fault else diagnostics.OK
    message = f"fault: {loop.fault}" if loop.fault else (
        f"tracking {loop.trajectory or '(hold)'}: max |e| {loop.stats.max_abs * 1e6:.1f} um")
    values = {
        "trajectory": loop.trajectory, "fault": loop.fault, "faults": loop.faults,
        "run_start_ns": loop.run[1], "run_faults": loop.run_faults,
        "error_max_m": loop.stats.max_abs, "error_rms_m": loop.stats.rms,
        "error_samples": loop.stats.n, "u_max_v": loop.stats.max_u,
        "saturated_samples": loop.saturated, "references_extrapolated": loop.extrapolated,
        "commands": loop.commands, "bad_inputs": loop.bad_inputs, **extra,
    }
    return level, message, values


def loop_settings(v: Mapping[str, Any], answer_silence: bool, simulated_clock: bool) -> LoopSettings:
    """The loop's limits from the node's parameters (the reference ones where it has them)."""
    return LoopSettings(int(v["stale_after_s"] * NS_PER_S), int(v.get("reference_timeout_s", 0.0) * NS_PER_S),
                        int(v.get("reference_max_age_s", 0.0) * NS_PER_S), answer_silence,
                        simulated_clock)


class _LoggedEvents(LoopEvents):
    """The loop's events in the node's log (one call site per message: rclpy throttles by it)."""

    def __init__(self, node: Node):
        self.log = node.get_logger()

    def fault(self, reason: str) -> None:
        self.log.error(f"fault: {reason}: 0 V", throttle_duration_sec=1.0)

    def clock_restarted(self) -> None:
        self.log.info("sample clock restarted (simulator reset): observers restart")

    def resent_unanswered(self, stamp_ns: int, pending: bool) -> None:
        self.log.warning(f"sample {stamp_ns} again, not answered yet (pending: {pending})",
                         throttle_duration_sec=1.0)

    def stream_not_begun(self, ignored: int) -> None:
        self.log.warning(f"the reference node began no new stream {AWAIT_STREAM_NS * 1e-6:.0f} ms "
                         f"after the clock restarted ({ignored} points ignored): its points "
                         "count again")


class PumpCommandNode(Node):
    """The shell of the module docstring around `role`'s law."""

    def __init__(self, role: PumpCommandRole, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process
        super().__init__(role.node_name, **node_options)
        self.role = role
        self.params = ParameterBinder(self, role.param_defs, role.config_files,
                                      validate=role.validate)
        v = self.params.values
        self.period_ns = int(round(NS_PER_S / v["rate_hz"]))
        law = role.build(self)
        self.loop = PumpCommandLoop(law, self.period_ns,
                                    loop_settings(v, role.answer_silence, self._sim_time()),
                                    role.follows_reference, _LoggedEvents(self))
        self.params.on_change = self._on_change
        self.pub_u = self.create_publisher(JointState, contract.CONTROL_COMMAND.name,
                                           contract.CONTROL_COMMAND.qos)
        self.u_batch = SeriesPublisher(self, contract.CONTROL_COMMAND_BATCH, [contract.PUMP_CHANNEL],
                                       self.period_ns)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_subscription(JointState, contract.SAMPLE.name, self._on_sample,
                                 contract.NEWEST_SAMPLE_QOS, raw=True)
        if role.follows_reference:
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
        self.get_logger().info(role.describe())

    def _sim_time(self) -> bool:
        """The node clock is the simulator's /clock (use_sim_time)."""
        return bool(self.get_parameter("use_sim_time").value)

    def _on_change(self, changed: dict[str, Any]) -> None:
        self.loop.settings = loop_settings(self.params.values, self.role.answer_silence,
                                           self._sim_time())
        self.role.on_change(changed)

    # ------------------------------------------------------------------ inputs
    def _on_sample(self, data: bytes) -> None:
        try:
            s = messages.sample_from_bytes(data)
        except messages.MessageError as exc:
            self.loop.bad_input()
            self.get_logger().warning(f"ignoring sample: {exc}", throttle_duration_sec=1.0)
            self.role.bad_sample(str(exc))
            return
        self._send(self.loop.on_sample(s, self.get_clock().now().nanoseconds, time.monotonic_ns()))

    def _on_reference(self, data: bytes) -> None:
        try:
            points = messages.reference_chunk_from_bytes(data)
        except messages.MessageError as exc:
            self.loop.bad_input()
            self.get_logger().warning(f"ignoring reference chunk: {exc}", throttle_duration_sec=1.0)
            return
        self._send(self.loop.on_reference(points))

    def _on_status(self, msg: String) -> None:
        try:
            st = Status.parse(msg.data)
        except ValueError:
            return
        self.loop.on_status(st)

    def _watchdog(self) -> None:
        self._send(self.loop.on_timer(self.get_clock().now().nanoseconds, time.monotonic_ns()))
        self.u_batch.poll()

    # ------------------------------------------------------------------ output
    def _send(self, answers: list[Answer]) -> None:
        for a in answers:
            self.pub_u.publish(messages.pump_voltage_bytes(a.u, a.stamp_ns))
            if not a.resend:
                self.u_batch.add(a.stamp_ns, (a.u,))
                self.role.answered(a)

    def _publish_diagnostics(self) -> None:
        level, message, values = self.role.report(self.loop)
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{self.role.node_name}: {self.role.label}", level, message,
                               {**values, **realtime.diagnostic_values()})))
