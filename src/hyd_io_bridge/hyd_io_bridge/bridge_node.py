"""ROS node `io_bridge`: the rig's I/O module over Modbus TCP, as the same sample contract the
simulator publishes -- the controller cannot tell which it runs against.

    ros2 run hyd_io_bridge io_bridge [--ros-args -p lockstep:=true]

A thread of its own runs the Modbus client: once per period one function-23 transaction writes
the actuator outputs (from /hyd/actuator/*, i.e. from the selector) and reads the input image,
which register_map.py converts to SI at this edge (Table 11 gains, encoder offset).
- Outputs are written only after the selector has sent the valve pattern and the load setpoint;
  until then the transactions only read.
- Real time: polls at `rate_hz`; a sample is published only if the rig's step counter moved
  (`stale_polls` polls without a move: the input is stale, nothing is published and an all-stop
  is requested) -- a stale sample is never sent as fresh. Stamp: the rig's step counter on the
  period grid, anchored at the time of the first read after a connect -- the I/O module samples
  on its own clock, so the stamps are its sampling instants, not the jitter of this thread's
  reads (a skipped step shows as a gap); re-anchored (a new clock, as after a reset) if they
  drift more than `MAX_DRIFT_NS` from the reads.
- The samples go out at the period on /hyd/sample and, for the observers, in 20 ms batches on
  /hyd/sample/batch.
- Real time: the pump command has an age limit of its own (`actuator_timeout_s`, read-only; rule 3
  of issue 12: a dead selector leaves no voltage on the outputs). No valid pump command for that
  long on the steady clock -- the selector died or froze -- and the outputs are written with 0 V
  and the mode-2 valve pattern (valve_modes.yaml; the load setpoint stays), logged once as an
  error and reported on /diagnostics (count, cause); the next valid pump command clears it (the
  selector's newest pump command and pattern are written again). Before the first pump command
  nothing is judged (0 V at power-up). Inactive in lockstep: the virtual rig does not step
  without an answer.
- Rule 7 of issue 12 (things that move the rig are refused while it runs): /hyd/io/zero_encoder
  and writes of `sensors.encoder_offset` are refused, with the reason, unless the selector -- heard on
  /hyd/safety/state -- is in mode 2 (not returning) or has an all-stop latched; no state heard,
  or a malformed one, refuses (hyd_msgs_util.selector_state).
- Lockstep (against the virtual rig): publishes the sample stamped step x period, waits for the
  pump command answering it, writes it; the rig then steps and the same transaction reads the
  next sample. An unanswered sample is sent again after `lockstep_resend_s`.
- A lost connection (error, timeout -- `io.modbus.timeout_s` in real time, `lockstep_timeout_s`
  in lockstep): an all-stop request on /hyd/safety/all_stop_request, no
  samples, and reconnection with a delay doubling from reconnect.min_s to reconnect.max_s.
- /hyd/io/zero_encoder (std_srvs/Trigger): the present position becomes x = 0; the offset is set
  as parameter `sensors.encoder_offset` (config/sensors.yaml) and, if `calibration_file` is set, stored there (Task 4).
- Full scale (register_map.py): an analogue input at its converter's top or bottom code is unknown
  -- published as NaN, after an all-stop request naming the sensor ("p_A at full scale (315 bar):
  sensor over range"), logged once per episode (until it reads in range again) and counted on
  /diagnostics. An output the converter cannot carry is refused, never clipped: 0 V and mode 2
  are written instead and an all-stop is requested.
The parts without ROS: modbus_link.py (the connection, reconnection with backoff), io_cycle.py
(one period: inputs -> sample, stamps, pacing, lockstep answer matching, what to publish and to
write), bridge_outputs.py (the actuator commands as output images: ranges, rule 3, full scale).
This node translates ROS <-> those.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String, UInt8MultiArray
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics, messages, realtime
from hyd_msgs_util.actuator_topics import subscribe_actuator_topics
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParameterBinder
from hyd_msgs_util.sample import OPTIONAL_CHANNELS, SAMPLE_CHANNELS, MeasuredSample
from hyd_msgs_util.selector_state import SelectorWatch, state_from_status
from hyd_msgs_util.sensor_params import ENCODER_OFFSET
from hyd_msgs_util.series_publisher import ClockPublisher, SeriesPublisher
from hyd_msgs_util.units import NS_PER_S

from .bridge_outputs import ActuatorOutputs
from .bridge_params import (CONFIG_FILES, NODE_NAME, link_config,
                            param_defs, values_problem)
from .io_cycle import IoCycle
from .modbus_link import run_with_reconnect
from .register_map import RegisterMap, RegisterMapError


class BridgeNode(Node):
    """ROS <-> the I/O cycle (see module docstring)."""

    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, param_defs(), CONFIG_FILES,
                                      validate=values_problem, on_change=self._on_change)
        v = self.params.values
        try:
            self.rmap = RegisterMap.from_parameters(v)
        except RegisterMapError as exc:  # a map that cannot be right: refused at start, with why
            raise StartupError(str(exc)) from None
        period_ns = int(round(NS_PER_S / v["rate_hz"]))
        self.lockstep: bool = v["lockstep"]
        self.pub_sample = self.create_publisher(JointState, contract.SAMPLE.name, contract.SAMPLE.qos)
        names = [c for c in SAMPLE_CHANNELS if self.rmap.has_p_b or c not in OPTIONAL_CHANNELS]
        self.sample_batch = SeriesPublisher(self, contract.SAMPLE_BATCH, names, period_ns)
        # lockstep: the simulated time comes with the samples, from this node (ClockPublisher)
        self.clock_pub = ClockPublisher(self) if self.lockstep else None
        self.pub_stop = self.create_publisher(String, contract.ALL_STOP_REQUEST.name,
                                              contract.ALL_STOP_REQUEST.qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.outputs = ActuatorOutputs(self.rmap, v["actuator_timeout_s"], self.lockstep)
        self.cycle = IoCycle(self.rmap, self.outputs, self, period_ns, self.lockstep,
                             v[ENCODER_OFFSET], v)
        subscribe_actuator_topics(self, self._on_pump, self._on_valves, self._on_load)
        self.create_service(Trigger, contract.IO_ZERO_ENCODER_SERVICE, self._on_zero)
        # rule 7: what the selector says (fail closed until heard); the encoder offset guarded
        self._selector = SelectorWatch(f"zero_encoder, {ENCODER_OFFSET}")
        self.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name,
                                 self._on_safety_state, contract.SAFETY_STATE.qos)
        self.add_on_set_parameters_callback(self._guard_moving_params)
        self.create_timer(1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(0.05, self.sample_batch.poll, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.done = Future()  # fails if the I/O thread dies: the node then ends with the reason
        self._thread = threading.Thread(target=self._run_guarded, name="modbus-client", daemon=True)
        self._thread.start()
        timing = "lockstep" if self.lockstep else f"{v['rate_hz']:g} Hz real time"
        self.get_logger().info(
            f"I/O bridge up: Modbus {v['io.modbus.host']}:{v['io.modbus.port']}, {timing}, "
            f"encoder offset {self.cycle.offset * 1e3:.3f} mm")

    # ------------------------------------------------------------------ BridgeSink (I/O thread)
    def publish_sample(self, s: MeasuredSample) -> None:
        if not self.context.ok():
            return  # shutting down (a signal): publishers are going away
        if self.clock_pub is not None:
            self.clock_pub.tick(s.stamp_ns)
        self.pub_sample.publish(messages.sample_bytes(s))
        self.sample_batch.add(s.stamp_ns, s.values())

    def request_all_stop(self, reason: str) -> None:
        if self.context.ok():
            self.pub_stop.publish(String(data=f"I/O bridge: {reason}"))

    def log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy's logger keys its state by the calling line
        logger = self.get_logger()
        if level == "error":
            logger.error(text)
        elif level == "warning":
            logger.warning(text)
        else:
            logger.info(text)

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # ------------------------------------------------------------------ actuator inputs
    def _on_pump(self, data: bytes) -> None:
        try:
            stamp, u = messages.pump_voltage_from_bytes(data)
        except messages.MessageError as exc:
            self._refuse(f"pump command refused: {exc}")
            return
        refusal, cleared = self.outputs.pump(stamp, u, time.monotonic())
        if refusal:
            self._refuse(refusal)
        elif cleared:
            self.cycle.stats["actuator_timeout_active"] = False
            self.get_logger().warning(f"fresh pump commands again after the actuator timeout: "
                                      f"{u:+.3f} V, the selector's outputs written again")

    def _on_valves(self, msg: UInt8MultiArray) -> None:
        try:
            self.outputs.valves(messages.valves_from_msg(msg))
        except messages.MessageError as exc:
            self._refuse(f"valve pattern refused: {exc}")

    def _on_load(self, msg: FluidPressure) -> None:
        try:
            refusal = self.outputs.load_setpoint(messages.load_pressure_from_msg(msg))
        except messages.MessageError as exc:
            refusal = f"load setpoint refused: {exc}"
        if refusal:
            self._refuse(refusal)

    def _refuse(self, reason: str) -> None:
        """An actuator command the outputs cannot carry: not written (the last valid one holds),
        and an all-stop requested -- whoever sends it is not the selector, or is broken."""
        self.cycle.stats["refused_commands"] += 1
        self.get_logger().error(f"{reason}: all-stop requested", throttle_duration_sec=1.0)
        self.pub_stop.publish(String(data=f"I/O bridge: {reason}"))

    # ------------------------------------------------------------------ the I/O thread
    def _run_guarded(self) -> None:
        c = self.cycle
        try:
            run_with_reconnect(lambda: link_config(self.params.values), self.rmap, c.stop,
                               c.session, c.on_connect, c.on_lost, c.on_retry)
        except BaseException as exc:  # noqa: BLE001 -- a dead I/O thread must not look alive
            c.on_lost(f"I/O thread failed: {exc!r}")
            self.done.set_exception(RuntimeError(f"I/O thread failed: {exc!r}"))

    # ------------------------------------------------------------------ services, parameters
    def _on_safety_state(self, msg: DiagnosticStatus) -> None:
        level, line = self._selector.update(state_from_status(msg))
        if level == "warning":
            self.get_logger().warning(line, throttle_duration_sec=1.0)
        elif level:
            self.get_logger().info(line)

    def _guard_moving_params(self, params: list[Parameter]) -> SetParametersResult:
        """Rule 7: a changed encoder offset moves x in the controller's eyes -- only while the
        selector holds the rig (the range and type checks are rclpy's and the binder's)."""
        for p in params:
            # (a set of the former name `encoder_offset` arrives here renamed: ParamDef.aliases)
            if p.name == ENCODER_OFFSET and p.value != self.params[ENCODER_OFFSET]:
                reason = self._selector.refusal()
                if reason:
                    reason = f"{ENCODER_OFFSET} refused: {reason}"
                    self.get_logger().warning(f"parameter set refused: {reason}")
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_zero(self, request, response):
        reason = self._selector.refusal()
        if reason:
            response.success, response.message = False, f"zero_encoder refused: {reason}"
            self.get_logger().warning(response.message)
            return response
        last = self.cycle.last
        if last is None:
            response.success, response.message = False, "no input image yet (not connected?)"
            return response
        result = self.set_parameters([Parameter(ENCODER_OFFSET, value=float(last.x_raw))])[0]
        if not result.successful:
            response.success, response.message = False, result.reason
            return response
        path = self.params["calibration_file"]
        if path:
            try:
                group, key = ENCODER_OFFSET.split(".")
                Path(path).write_text(yaml.safe_dump({NODE_NAME: {"ros__parameters": {
                    group: {key: float(last.x_raw)}}}}))
            except OSError as exc:
                response.success, response.message = False, f"offset set, not stored: {exc}"
                return response
        response.success = True
        response.message = (f"encoder offset {last.x_raw * 1e3:.3f} mm: x = 0 here"
                            + (f" (stored in {path})" if path else ""))
        self.get_logger().info(response.message)
        return response

    def _on_change(self, changed: dict[str, Any]) -> None:
        if ENCODER_OFFSET in changed:
            self.cycle.offset = self.params[ENCODER_OFFSET]

    def _publish_diagnostics(self) -> None:
        c = self.cycle
        level = diagnostics.OK if c.connected else diagnostics.ERROR
        message = "connected" if c.connected else f"not connected: {c.last_error}"
        if c.stats["actuator_timeout_active"]:
            level = diagnostics.ERROR
            message = f"actuator timeout: {c.stats['actuator_timeout_cause']}; {message}"
        over = c.over
        if over:
            level = diagnostics.ERROR
            message += "; " + "; ".join(self.rmap.over_range_text(ch) for ch in over)
        values = {**c.stats, "refused_outputs": self.outputs.refused_outputs,
                  "over_range": ",".join(over), "connected": c.connected,
                  "last_error": c.last_error, "encoder_offset_m": c.offset,
                  "rtt_max_ms": c.rtt_max_s * 1e3, **realtime.diagnostic_values()}
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: Modbus I/O", level, message, values,
                               hardware_id="rig I/O module")))

    def close(self) -> None:
        self.cycle.stop.set()
        self.outputs.wake()
        self._thread.join(timeout=2.0)


def main(args=None) -> int:
    return run_node(BridgeNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
