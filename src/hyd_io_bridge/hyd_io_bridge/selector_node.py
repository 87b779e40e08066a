"""ROS node `selector`: the five-mode valve selector with manual override and all-stop.

    ros2 run hyd_io_bridge selector

The only publisher of the actuator topics (pump voltage, valves, load pressure). Inputs: the
controller's /hyd/control/pump_voltage, the manual /hyd/manual/pump_voltage, mode requests
(/hyd/selector/mode_request or the /hyd/selector/set_mode_N services), all-stop requests
(/hyd/selector/all_stop service or /hyd/safety/all_stop_request), and the measured samples.
The latched all-stop state is published on /hyd/safety/state (transient local: a node that starts
later sees it). Every event goes to the log and /diagnostics with its reason. Logic: selector.py.
"""
from __future__ import annotations

import time
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String, UInt8, UInt8MultiArray
from std_srvs.srv import SetBool, Trigger

from hyd_msgs_util import contract, diagnostics, messages, realtime
from hyd_msgs_util.age_window import AgeWindow
from hyd_msgs_util.node_main import paced_by_the_simulator, run_node
from hyd_msgs_util.loop_params import LOOP_CONFIG, REALTIME_CONFIG
from hyd_msgs_util.ros_params import ParameterBinder
from hyd_msgs_util.series_publisher import SeriesPublisher
from hyd_msgs_util.stop_causes import StopCause
from hyd_msgs_util.text_topics import decode_stop_request
from hyd_msgs_util.units import NS_PER_S, PA_PER_BAR
from hyd_msgs_util.valve_mode_params import valve_mode_param_defs
from hyd_msgs_util.valve_modes import MODE_NUMBERS, pattern_to_str, table_from_parameters

from .selector import Actuation, Selector
from .selector_params import PARAM_DEFS, limits_from

NODE_NAME = contract.SELECTOR_NODE
WATCHDOG_TIMER_S = 0.01
"""The watchdogs' timer period when no sample comes to judge them (a trip up to this late)."""
CONFIG_FILES = ("valve_modes.yaml", LOOP_CONFIG, REALTIME_CONFIG, "selector.yaml")

class SelectorNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, (*valve_mode_param_defs(), *PARAM_DEFS), CONFIG_FILES,
                                      validate=lambda v: limits_from(v).problem(),
                                      on_change=self._on_change)
        v = self.params.values
        limits = limits_from(v)
        # start-up: idle in mode 2 at 0 V, not latched -- nothing moves before a mode request
        self.sel = Selector(table_from_parameters(v), limits, v["load_pressure"],
                            v["return.start_position"], v["return.tolerance"])
        self._create_interfaces(v)
        self._create_timers(v)
        self._sent_pattern = self._sent_load = None
        self._stop_latency_ns = []   # request -> 0 V published, per all-stop [ns]
        self._ages = AgeWindow(10_000)  # controller commands' ages on arrival (the newest 10 s)
        # "commands": pump commands sent; "controller_commands": the controller's received (a
        # session waits for these to know the selector hears a newly started controller)
        self._counts = {"commands": 0, "controller_commands": 0, "stops": 0, "resets": 0,
                        "refused": 0, "bad_inputs": 0, "manual_timeouts": 0}
        self._emit(Actuation(0.0, self.sel.pattern, self.sel.load_pressure, 0), force=True)
        self._publish_state()
        self.get_logger().info(f"selector up: mode {self.sel.mode}, load "
                               f"{self.sel.load_pressure / PA_PER_BAR:.1f} bar, watchdog "
                               f"{limits.watchdog_s * 1e3:.0f} ms, pressure limit "
                               f"{limits.pressure_limit / PA_PER_BAR:.0f} bar")

    def _create_interfaces(self, v: Mapping[str, Any]) -> None:
        """Publishers, subscriptions and services (contract.py names them)."""
        self.pub_u = self.create_publisher(JointState, contract.PUMP_VOLTAGE.name, contract.PUMP_VOLTAGE.qos)
        self.u_batch = SeriesPublisher(self, contract.PUMP_VOLTAGE_BATCH, [contract.PUMP_CHANNEL],
                                       int(round(NS_PER_S / v["rate_hz"])))
        self.pub_valves = self.create_publisher(UInt8MultiArray, contract.VALVES.name, contract.VALVES.qos)
        self.pub_load = self.create_publisher(FluidPressure, contract.LOAD_PRESSURE.name,
                                              contract.LOAD_PRESSURE.qos)
        self.pub_state = self.create_publisher(DiagnosticStatus, contract.SAFETY_STATE.name,
                                               contract.SAFETY_STATE.qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        # the loop's 1 kHz topics raw (messages.sample_bytes: no message conversion)
        self.create_subscription(JointState, contract.SAMPLE.name, self._on_sample,
                                 contract.SAMPLE.qos, raw=True)
        self.create_subscription(JointState, contract.CONTROL_COMMAND.name, self._on_controller,
                                 contract.CONTROL_COMMAND.qos, raw=True)
        self.create_subscription(JointState, contract.MANUAL_COMMAND.name, self._on_manual,
                                 contract.MANUAL_COMMAND.qos)
        self.create_subscription(UInt8, contract.MODE_REQUEST.name, self._on_mode_request,
                                 contract.MODE_REQUEST.qos)
        self.create_subscription(String, contract.ALL_STOP_REQUEST.name, self._on_stop_request,
                                 contract.ALL_STOP_REQUEST.qos)
        self.create_service(Trigger, contract.SELECTOR_ALL_STOP_SERVICE, self._srv_all_stop)
        self.create_service(Trigger, contract.SELECTOR_RESET_SERVICE, self._srv_reset)
        self.create_service(SetBool, contract.SELECTOR_MANUAL_SERVICE, self._srv_manual)
        self.create_service(Trigger, contract.SELECTOR_RETURN_SERVICE, self._srv_return)
        for n in MODE_NUMBERS:
            self.create_service(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=n),
                                lambda req, res, n=n: self._srv_mode(n, res))

    def _create_timers(self, v: Mapping[str, Any]) -> None:
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # The watchdogs are judged at every sample (1 ms resolution while samples come, at no
        # cost of a message event) and by this timer when they stop; it fires even if sim time
        # stops. (A 500 Hz timer cost the loop's core a few per cent.)
        self.create_timer(WATCHDOG_TIMER_S, self._watchdog, clock=steady)
        # Lockstep (on the simulator's time): the selector's own answers -- idle, stopped,
        # manual, returning -- go out one period of wall time apart, as on the rig. Answered at
        # once, the simulator and the selector answered each other flat out and starved the
        # processes beside them (a service reply lost, seen: a 10 s wait). A forwarded
        # controller command and an all-stop go out at once.
        self._paced = paced_by_the_simulator(self)
        self._pace_s = 1.0 / v["rate_hz"]
        self._pending: Actuation | None = None
        self._last_own = 0.0
        self._pace_timer = self.create_timer(self._pace_s, self._send_pending, clock=steady)
        self._pace_timer.cancel()
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    # ------------------------------------------------------------------ plumbing
    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _emit(self, act: Actuation | None, force: bool = False) -> None:
        """Send an Actuation: valves and load only when they change (latched topics), then the
        pump voltage -- so a pattern change is out before the command of the same period."""
        if act is None:
            return
        if force or act.pattern != self._sent_pattern:
            self.pub_valves.publish(messages.valves_msg(act.pattern))
            self._sent_pattern = act.pattern
        if force or act.load_pressure != self._sent_load:
            self.pub_load.publish(messages.load_pressure_msg(act.load_pressure, act.stamp_ns))
            self._sent_load = act.load_pressure
        self.pub_u.publish(messages.pump_voltage_bytes(act.u, act.stamp_ns))
        self.u_batch.add(act.stamp_ns, (act.u,))
        self._counts["commands"] += 1
        self._flush_events()

    def _flush_events(self) -> None:
        changed = False
        for ev in self.sel.take_events():
            changed = True
            if ev.kind == "stop":
                self._counts["stops"] += 1
                self.get_logger().error(ev.text)
            elif ev.kind == "manual_stale":
                self._counts["manual_timeouts"] += 1
                self.get_logger().error(ev.text)
            elif ev.kind == "refused":
                self._counts["refused"] += 1
                self.get_logger().warning(ev.text)
            else:
                if ev.kind == "reset":
                    self._counts["resets"] += 1
                self.get_logger().info(ev.text)
        if changed:
            self._publish_state()

    def _stop(self, cause: str, code: StopCause = StopCause.REQUEST) -> None:
        t0 = time.monotonic_ns()
        self._emit(self.sel.all_stop(cause, code))
        self._stop_latency_ns.append(time.monotonic_ns() - t0)

    def _on_change(self, changed: dict[str, Any]) -> None:
        v = self.params.values
        self.sel.load_pressure = v["load_pressure"]
        self.sel.start_position = v["return.start_position"]
        self.sel.start_tolerance = v["return.tolerance"]
        if "load_pressure" in changed:
            self._emit(Actuation(self.sel._u_now(), self.sel.pattern, self.sel.load_pressure,
                                 self.sel.last.sample.stamp_ns if self.sel.last.sample else 0))

    # ------------------------------------------------------------------ inputs
    def _on_sample(self, data: bytes) -> None:
        try:
            s = messages.sample_from_bytes(data)
        except messages.MessageError as exc:
            self._counts["bad_inputs"] += 1
            self._stop(str(exc), StopCause.BAD_INPUT)  # "bad sample: <why>"
            return
        now, wall = self._now(), time.monotonic()
        own = not self.sel.forwarding
        was_stopped = self.sel.stopped
        act = self.sel.on_sample(s, now, wall)
        if (act is not None and self._paced and own and self.sel.stopped == was_stopped
                and wall - self._last_own < self._pace_s):
            self._pending = act      # the newest own answer goes out when its period is up
            self._pace_timer.reset()
        else:
            if act is not None and own:
                self._last_own = wall
            self._emit(act)
        self._emit(self.sel.tick(now, wall))

    def _send_pending(self) -> None:
        self._pace_timer.cancel()
        act, self._pending = self._pending, None
        if act is None or self.sel.forwarding:
            return  # a mode request since has answered the sample (its Actuation went out)
        self._last_own = time.monotonic()
        # the state may have changed meanwhile (a stop, the manual command): what holds now
        self._emit(Actuation(self.sel._u_now(), self.sel.pattern, self.sel.load_pressure,
                             act.stamp_ns))

    def _on_controller(self, data: bytes) -> None:
        try:
            stamp, u = messages.pump_voltage_from_bytes(data)
        except messages.MessageError as exc:
            self._counts["bad_inputs"] += 1
            self._stop(f"bad controller command: {exc}", StopCause.BAD_INPUT)
            return
        self._counts["controller_commands"] += 1
        if not self.get_clock().ros_time_is_active:   # the loop latency (sim time: none)
            self._ages.add((self._now() - stamp) / NS_PER_S)
        self._emit(self.sel.on_controller(stamp, u, self._now(), time.monotonic()))

    def _on_manual(self, msg: JointState) -> None:
        try:
            _, u = messages.pump_voltage_from_msg(msg)
        except messages.MessageError as exc:
            self._counts["bad_inputs"] += 1
            self._stop(f"bad manual command: {exc}", StopCause.BAD_INPUT)
            return
        _, act = self.sel.on_manual(u, time.monotonic())
        self._emit(act)
        self._flush_events()

    def _on_mode_request(self, msg: UInt8) -> None:
        _, act = self.sel.request_mode(int(msg.data), self._now(), time.monotonic())
        self._emit(act)
        self._flush_events()

    def _on_stop_request(self, msg: String) -> None:
        # Transient local: a selector that starts while a request is kept on it latches with its
        # cause -- on purpose (a stop request is never dropped) and harmless: a latched selector
        # is in mode 2 at 0 V like an idle one, and a deliberate reset clears it.
        self._stop(f"requested on {contract.ALL_STOP_REQUEST.name}: {decode_stop_request(msg.data)}")

    def _watchdog(self) -> None:
        act = self.sel.tick(self._now(), time.monotonic())
        if act is not None:
            self._emit(act)
        self._flush_events()  # e.g. the manual dead-man while stopped: no Actuation, an event
        self.u_batch.poll()

    # ------------------------------------------------------------------ services
    def _srv_all_stop(self, request, response):
        self._stop("all-stop service")
        response.success, response.message = True, f"all-stop latched: {self.sel.cause}"
        return response

    def _srv_reset(self, request, response):
        reply = self.sel.request_reset(self._now(), "reset service")
        self._flush_events()
        if reply.changed:
            self._emit(Actuation(0.0, self.sel.pattern, self.sel.load_pressure,
                                 self.sel.last.sample.stamp_ns if self.sel.last.sample else 0))
        return reply.fill(response)

    def _srv_manual(self, request, response):
        reason = self.sel.set_manual(bool(request.data))
        self._flush_events()
        response.success = not reason
        response.message = reason or f"manual override {'on' if request.data else 'off'}"
        return response

    def _srv_mode(self, n: int, response):
        reason, act = self.sel.request_mode(n, self._now(), time.monotonic())
        self._emit(act)
        self._flush_events()
        response.success = not reason
        response.message = reason or f"mode {n}: {pattern_to_str(self.sel.pattern)}"
        return response

    def _srv_return(self, request, response):
        reason = self.sel.return_to_start()
        self._flush_events()
        response.success = not reason
        response.message = reason or "returning to the start with mode 3"
        return response

    # ------------------------------------------------------------------ reporting
    def _state_status(self) -> DiagnosticStatus:
        sel = self.sel
        level = diagnostics.ERROR if sel.stopped else diagnostics.OK
        message = f"ALL STOP: {sel.cause}" if sel.stopped else (
            f"mode {sel.mode}{' (manual)' if sel.manual else ''}{' (returning)' if sel.returning else ''}")
        return diagnostics.status("selector: safety state", level, message, {
            "stopped": sel.stopped, "cause": sel.cause, "cause_code": sel.cause_code.value,
            "also": " | ".join(sel.also), "mode": sel.mode, "pattern": pattern_to_str(sel.pattern),
            "manual": sel.manual, "manual_u_v": sel.u_manual, "returning": sel.returning, "direction": sel.direction()})

    def _publish_state(self) -> None:
        self.pub_state.publish(self._state_status())

    def _publish_diagnostics(self) -> None:
        # the state again once a second, beside its changes: a subscriber that missed a change
        # (Fast DDS over shared memory has lost samples to a reader after another process was
        # SIGKILLed, eProsima/Fast-DDS#5469) is right again within a second, not at the next one
        self._publish_state()
        st = self._state_status()
        lat = sorted(self._stop_latency_ns)
        st.values += [KeyValue(key=k, value=str(v)) for k, v in self._counts.items()]
        st.values.append(KeyValue(key="fenced_controller_commands", value=str(self.sel.fenced)))
        # the loop's latency: a command's arrival minus its sample's stamp (README, "Two machines")
        st.values += [KeyValue(key=k, value=v)
                      for k, v in {**realtime.diagnostic_values(), **self._ages.summary_ms()}.items()]
        if lat:
            st.values.append(KeyValue(key="all_stop_reaction_max_us", value=f"{lat[-1] / 1e3:.1f}"))
        self.pub_diag.publish(diagnostics.array(self.get_clock().now().to_msg(), st))


def main(args=None) -> int:
    return run_node(SelectorNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
