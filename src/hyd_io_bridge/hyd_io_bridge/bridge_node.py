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
- Lockstep (against the virtual rig): publishes the sample stamped step x period, waits for the
  pump command answering it, writes it; the rig then steps and the same transaction reads the
  next sample. An unanswered sample is sent again after `lockstep_resend_s`.
- A lost connection (error, timeout -- `io.modbus.timeout_s` in real time, `lockstep_timeout_s`
  in lockstep): an all-stop request on /hyd/safety/all_stop_request, no
  samples, and reconnection with a delay doubling from reconnect.min_s to reconnect.max_s.
- /hyd/io/zero_encoder (std_srvs/Trigger): the present position becomes x = 0; the offset is set
  as parameter `encoder_offset` and, if `calibration_file` is set, stored there (Task 4).
"""
from __future__ import annotations

import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String, UInt8MultiArray
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.sample import OPTIONAL_CHANNELS, SAMPLE_CHANNELS, MeasuredSample
from hyd_msgs_util.series_publisher import ClockPublisher, SeriesPublisher
from hyd_msgs_util.valve_modes import ALL_STOP_MODE, default_mode_table

from .modbus_params import io_param_defs
from .register_map import INPUTS, RawInputs, RegisterMap

NODE_NAME = "io_bridge"
CONFIG_FILES = ("io_bridge.yaml", REALTIME_CONFIG)
MAX_DRIFT_NS = 50_000_000
"""Real time: stamps from the rig's step counter that drift this far from the reads re-anchor
(a new clock: the controller restarts its observers). Half the controller's 0.1 s stale limit;
a rig process that stalls for less keeps its clock. (A real I/O module's crystal at 50 ppm
drifts that far in about 17 minutes.)"""
ZERO_ENCODER_SERVICE = "/hyd/io/zero_encoder"

PARAM_DEFS = (
    ParamDef("rate_hz", "poll rate (real time)", "Hz", 1.0, 5000.0, read_only=True),
    ParamDef("lockstep", "step the virtual rig one period per command", read_only=True, kind=bool),
    ParamDef("lockstep_resend_s", "lockstep: send an unanswered sample again after", "s", 0.01, 10.0),
    ParamDef("lockstep_timeout_s", "lockstep: a transaction not answered within this counts as "
             "lost (replaces io.modbus.timeout_s)", "s", 0.01, 60.0, read_only=True),
    ParamDef("stale_polls", "real time: polls with an unchanged step counter = stale", "", 2, 100000,
             kind=int),
    ParamDef("encoder_offset", "raw encoder reading at x = 0", "m", -100.0, 100.0),
    ParamDef("calibration_file", "YAML file for the encoder offset ('' = not stored)", kind=str),
    ParamDef("reconnect.min_s", "first reconnect delay", "s", 0.01, 60.0),
    ParamDef("reconnect.max_s", "longest reconnect delay", "s", 0.01, 600.0),
    *REALTIME_DEFS,
)


class ModbusLink:
    """One Modbus TCP connection: FC23 write-outputs-read-inputs, or a read of the inputs."""

    def __init__(self, host: str, port: int, device_id: int, timeout: float, rmap: RegisterMap):
        from pymodbus.client import ModbusTcpClient  # checked in BridgeNode.__init__
        self.client = ModbusTcpClient(host, port=port, timeout=timeout, retries=0)
        self.device_id, self.rmap = device_id, rmap

    def connect(self) -> bool:
        return bool(self.client.connect())

    def close(self) -> None:
        self.client.close()

    def _check(self, r, what: str):
        if r.isError():
            raise ConnectionError(f"{what}: {r}")
        return r

    def read(self) -> list[int]:
        r = self._check(self.client.read_holding_registers(
            self.rmap.input_address, count=len(INPUTS), device_id=self.device_id), "read inputs")
        return list(r.registers)

    def exchange(self, outputs: list[int]) -> list[int]:
        r = self._check(self.client.readwrite_registers(
            read_address=self.rmap.input_address, read_count=len(INPUTS),
            write_address=self.rmap.output_address, values=outputs, device_id=self.device_id),
            "write outputs / read inputs")
        return list(r.registers)


class BridgeNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        try:
            import pymodbus.client  # noqa: F401 -- fail at start-up, not later in the I/O thread
        except ImportError as exc:
            raise StartupError(f"pymodbus is not installed ({exc}): "
                               "pip install -r config/requirements.txt") from exc
        self.params = ParameterBinder(self, (*io_param_defs(), *PARAM_DEFS), CONFIG_FILES,
                                      validate=_validate, on_change=self._on_change)
        v = self.params.values
        self.rmap = RegisterMap.from_parameters(v)
        self.period_ns = int(round(1e9 / v["rate_hz"]))
        self.lockstep: bool = v["lockstep"]
        self.offset: float = v["encoder_offset"]
        self.pub_sample = self.create_publisher(JointState, contract.SAMPLE.name, contract.SAMPLE.qos)
        names = [c for c in SAMPLE_CHANNELS if self.rmap.has_p_b or c not in OPTIONAL_CHANNELS]
        self.sample_batch = SeriesPublisher(self, contract.SAMPLE_BATCH, names, self.period_ns)
        # lockstep: the simulated time comes with the samples, from this node (ClockPublisher)
        self.clock_pub = ClockPublisher(self) if self.lockstep else None
        self._anchor: Optional[tuple[int, int]] = None  # real time: (step, stamp [ns]) of the grid
        self.pub_stop = self.create_publisher(String, contract.ALL_STOP_REQUEST.name,
                                              contract.ALL_STOP_REQUEST.qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_subscription(JointState, contract.PUMP_VOLTAGE.name, self._on_pump,
                                 contract.PUMP_VOLTAGE.qos, raw=True)
        self.create_subscription(UInt8MultiArray, contract.VALVES.name, self._on_valves,
                                 contract.VALVES.qos)
        self.create_subscription(FluidPressure, contract.LOAD_PRESSURE.name, self._on_load,
                                 contract.LOAD_PRESSURE.qos)
        self.create_service(Trigger, ZERO_ENCODER_SERVICE, self._on_zero)
        self.create_timer(1.0, self._publish_diagnostics, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(0.05, self.sample_batch.poll, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        # what the actuators get: until the selector says otherwise, 0 V and mode 2 (fail closed)
        self._cv = threading.Condition()
        self._u = 0.0
        # lockstep: answers by the stamp they answer -- a later command for another stamp (the
        # selector's reply to a mode request, say) must not hide the answer to the present sample
        self._answers: "OrderedDict[int, float]" = OrderedDict()
        self._pattern = default_mode_table().mode(ALL_STOP_MODE).pattern
        self._load = 0.0
        # outputs are driven only once the selector has said what the valves and the load setpoint
        # are; until then the transactions only read (the module keeps its power-up outputs)
        self._have = {"valves": False, "load": False}
        self._stop = threading.Event()
        self._last: Optional[RawInputs] = None
        self._stats = {"refused_commands": 0, "transactions": 0, "samples": 0, "errors": 0, "reconnects": 0,
                       "stale_polls": 0, "resends": 0}
        self._connected = False
        self._last_error = ""
        self._rtt_max = 0.0
        self.done = Future()  # fails if the I/O thread dies: the node then ends with the reason
        self._thread = threading.Thread(target=self._run_guarded, name="modbus-client", daemon=True)
        self._thread.start()
        timing = "lockstep" if self.lockstep else f"{v['rate_hz']:g} Hz real time"
        self.get_logger().info(
            f"I/O bridge up: Modbus {v['io.modbus.host']}:{v['io.modbus.port']}, {timing}, "
            f"encoder offset {self.offset * 1e3:.3f} mm")

    # ------------------------------------------------------------------ actuator inputs
    def _on_pump(self, data: bytes) -> None:
        try:
            stamp, u = messages.pump_voltage_from_bytes(data)
        except messages.MessageError as exc:
            self._refuse(f"pump command refused: {exc}")
            return
        problem = self.rmap.output_problem(u=u)
        if problem:
            self._refuse(f"pump command refused: {problem}")
            return
        with self._cv:
            self._u = u
            self._answers[stamp] = self._u
            while len(self._answers) > 64:
                self._answers.popitem(last=False)
            self._cv.notify_all()

    def _on_valves(self, msg: UInt8MultiArray) -> None:
        try:
            pattern = messages.valves_from_msg(msg)
        except messages.MessageError as exc:
            self._refuse(f"valve pattern refused: {exc}")
            return
        with self._cv:
            self._pattern = pattern
            self._have["valves"] = True

    def _on_load(self, msg: FluidPressure) -> None:
        try:
            p = messages.load_pressure_from_msg(msg)
        except messages.MessageError as exc:
            self._refuse(f"load setpoint refused: {exc}")
            return
        problem = self.rmap.output_problem(load_pressure=p)
        if problem:
            self._refuse(f"load setpoint refused: {problem}")
            return
        with self._cv:
            self._load = p
            self._have["load"] = True

    def _refuse(self, reason: str) -> None:
        """An actuator command the outputs cannot carry: not written (the last valid one holds),
        and an all-stop requested -- whoever sends it is not the selector, or is broken."""
        self._stats["refused_commands"] += 1
        self.get_logger().error(f"{reason}: all-stop requested", throttle_duration_sec=1.0)
        self.pub_stop.publish(String(data=f"I/O bridge: {reason}"))

    def _outputs(self, answer_step: int, u: Optional[float] = None) -> Optional[list[int]]:
        """The output image (pump voltage `u`, default the newest command), or None while the
        outputs are not yet known (read only)."""
        with self._cv:
            if not all(self._have.values()):
                return None
            return self.rmap.encode_outputs(answer_step, self._u if u is None else u,
                                            self._load, self._pattern)

    # ------------------------------------------------------------------ the I/O thread
    def _run_guarded(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # noqa: BLE001 -- a dead I/O thread must not look alive
            self._lost(f"I/O thread failed: {exc!r}")
            self.done.set_exception(RuntimeError(f"I/O thread failed: {exc!r}"))

    def _run(self) -> None:
        v = self.params.values
        delay = v["reconnect.min_s"]
        while not self._stop.is_set():
            # lockstep: the virtual rig does not move while an answer is late, so a slow answer
            # (a loaded machine, a GC pause in the rig process) is no hazard -- a dead link is
            timeout = v["lockstep_timeout_s"] if self.lockstep else v["io.modbus.timeout_s"]
            link = ModbusLink(v["io.modbus.host"], v["io.modbus.port"], v["io.modbus.device_id"],
                              timeout, self.rmap)
            try:
                if not link.connect():
                    raise ConnectionError("cannot connect")
                self._connected = True
                if self._stats["reconnects"] or self._last_error:
                    self.get_logger().info("Modbus connection (re)established")
                delay = v["reconnect.min_s"]
                (self._loop_lockstep if self.lockstep else self._loop_realtime)(link)
            except (ConnectionError, OSError) as exc:
                self._lost(str(exc))
            except Exception as exc:  # noqa: BLE001 -- pymodbus raises its own exception classes
                self._lost(f"{type(exc).__name__}: {exc}")
            finally:
                link.close()
            if self._stop.wait(delay):
                break
            self._stats["reconnects"] += 1
            delay = min(delay * 2.0, v["reconnect.max_s"])

    def _lost(self, why: str) -> None:
        self._stats["errors"] += 1
        if self._connected or not self._last_error:
            self.get_logger().error(f"Modbus connection lost ({why}): all-stop requested, reconnecting")
            if self.context.ok():
                self.pub_stop.publish(String(data=f"I/O bridge: Modbus connection lost ({why})"))
        self._connected = False
        self._last_error = why
        self._last = None  # nothing old is ever sent as fresh after a reconnect
        self._anchor = None  # a new connection starts a new sample clock

    def _publish_inputs(self, inp: RawInputs, stamp_ns: int) -> None:
        if not self.context.ok():
            return
        s = MeasuredSample(stamp_ns=stamp_ns, x=inp.x_raw - self.offset, p_a=inp.p_a, p_b=inp.p_b,
                           p_l=inp.p_l, alpha=inp.alpha, end_left=inp.end_left,
                           end_right=inp.end_right, x_raw=inp.x_raw)
        if self.clock_pub is not None:
            self.clock_pub.tick(s.stamp_ns)
        self.pub_sample.publish(messages.sample_bytes(s))
        self.sample_batch.add(s.stamp_ns, s.values())
        self._stats["samples"] += 1

    def _stamp_of(self, step: int) -> int:
        """Real time: the sampling instant of the rig's step `step` on the anchored grid [ns]."""
        now = self.get_clock().now().nanoseconds
        if self._anchor is not None:
            stamp = self._anchor[1] + (step - self._anchor[0]) * self.period_ns
            if step >= self._anchor[0] and abs(stamp - now) <= MAX_DRIFT_NS:
                return stamp
            self.get_logger().warning(
                f"sample clock re-anchored: the rig's step {step} is "
                f"{(stamp - now) * 1e-6:+.1f} ms from this PC's clock", throttle_duration_sec=1.0)
        self._anchor = (step, now)
        return now

    def _exchange(self, link: ModbusLink, outputs: Optional[list[int]]) -> RawInputs:
        t0 = time.perf_counter()
        regs = link.read() if outputs is None else link.exchange(outputs)
        self._rtt_max = max(self._rtt_max, time.perf_counter() - t0)
        self._stats["transactions"] += 1
        return self.rmap.decode_inputs(regs)

    def _loop_lockstep(self, link: ModbusLink) -> None:
        resend = self.params["lockstep_resend_s"]
        inp = self._exchange(link, None)
        last_step = -1
        while not self._stop.is_set():
            if inp.step < last_step:
                # the rig restarted (a reset): answers held for the old run's stamps would be
                # taken for answers to the new run's samples of the same stamps -- drop them
                with self._cv:
                    self._answers.clear()
            last_step = inp.step
            self._last = inp
            stamp = inp.step * self.period_ns
            self._publish_inputs(inp, stamp)
            with self._cv:
                answered = self._cv.wait_for(lambda: stamp in self._answers or self._stop.is_set(),
                                             timeout=resend)
                # the answer to this sample -- not whatever command came in last (a re-answer of
                # an earlier sample, the selector's reply to a mode request) by the time we write
                u = self._answers.get(stamp, self._u)
                for later in [k for k in self._answers if k > stamp]:
                    del self._answers[later]  # answers to samples not sent yet: an old run's
            if not answered:
                self._stats["resends"] += 1
                self.get_logger().warning(
                    f"lockstep: no answer to the sample of step {inp.step} within {resend:g} s: "
                    f"sending it again (answers held for stamps {list(self._answers)[-3:]})",
                    throttle_duration_sec=1.0)
                inp = self._exchange(link, None)  # send it again (or the rig was reset meanwhile)
                continue
            inp = self._exchange(link, self._outputs(inp.step, u))

    def _loop_realtime(self, link: ModbusLink) -> None:
        stale = 0
        step: Optional[int] = None
        period = self.period_ns * 1e-9
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            pause = next_t - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            elif pause < -0.1:
                next_t = time.monotonic()  # far behind (the process was stopped): resynchronise
            inp = self._exchange(link, self._outputs(step or 0))
            if inp.step != step:
                step, stale = inp.step, 0
                self._last = inp
                self._publish_inputs(inp, self._stamp_of(inp.step))
            else:
                stale += 1
                self._stats["stale_polls"] += 1
                if stale == self.params["stale_polls"]:
                    self.get_logger().error("input image stale: the rig's step counter stopped")
                    self.pub_stop.publish(String(data="I/O bridge: input image stale"))

    # ------------------------------------------------------------------ services, parameters
    def _on_zero(self, request, response):
        last = self._last
        if last is None:
            response.success, response.message = False, "no input image yet (not connected?)"
            return response
        result = self.set_parameters([Parameter("encoder_offset", value=float(last.x_raw))])[0]
        if not result.successful:
            response.success, response.message = False, result.reason
            return response
        path = self.params["calibration_file"]
        if path:
            try:
                Path(path).write_text(yaml.safe_dump({NODE_NAME: {"ros__parameters": {
                    "encoder_offset": float(last.x_raw)}}}))
            except OSError as exc:
                response.success, response.message = False, f"offset set, not stored: {exc}"
                return response
        response.success = True
        response.message = (f"encoder offset {last.x_raw * 1e3:.3f} mm: x = 0 here"
                            + (f" (stored in {path})" if path else ""))
        self.get_logger().info(response.message)
        return response

    def _on_change(self, changed: dict[str, Any]) -> None:
        if "encoder_offset" in changed:
            self.offset = self.params["encoder_offset"]

    def _publish_diagnostics(self) -> None:
        level = diagnostics.OK if self._connected else diagnostics.ERROR
        message = "connected" if self._connected else f"not connected: {self._last_error}"
        values = {**self._stats, "connected": self._connected, "last_error": self._last_error,
                  "encoder_offset_m": self.offset, "rtt_max_ms": self._rtt_max * 1e3}
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: Modbus I/O", level, message, values,
                               hardware_id="rig I/O module")))

    def close(self) -> None:
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        self._thread.join(timeout=2.0)


def _validate(v: Mapping[str, Any]) -> str:
    if v["reconnect.max_s"] < v["reconnect.min_s"]:
        return "reconnect.max_s must not be below reconnect.min_s"
    return ""


def main(args=None) -> int:
    return run_node(BridgeNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
