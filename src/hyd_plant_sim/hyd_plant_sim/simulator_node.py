"""ROS node `plant_sim`: the simulated rig, publishing the same measured sample as the real one.

    ros2 run hyd_plant_sim simulator [--ros-args -p lockstep:=true]

Subscribes to the actuator commands (pump voltage, valve pattern, load pressure setpoint) and
publishes the measured sample every period -- the loop's topic -- and for the observers the same
samples in batches (/hyd/sample/batch) and, for evaluation, the true state in batches
(/hyd/sim/ground_truth), 20 ms per message (contract: the per-period budget):
- real time: a wall-clock timer at `rate_hz` advances the plant with the latest valid commands;
- lockstep: the plant advances exactly one period per pump command that answers the current
  sample (its stamp equals the sample's), and /clock carries the simulated time, so a closed loop
  runs deterministically and as fast as the graph can go. /clock is sent every 20 ms of
  simulated time (and at a reset), not every period: the watchdogs that read it act on tens of
  milliseconds. If no answer comes within `lockstep_resend_s`, the current sample is sent again
  (a best-effort sample may be lost).
Service /hyd/sim/reset (std_srvs/Trigger) restores the initial state. Diagnostics at 1 Hz.
All parameters: config/plant_sim.yaml, rig_model.yaml, valve_modes.yaml.
"""
from __future__ import annotations

import time
from typing import Any, Mapping

from rclpy.clock import Clock as SteadyClock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray
from std_srvs.srv import Trigger
from diagnostic_msgs.msg import DiagnosticArray

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.series_publisher import ClockPublisher, SeriesPublisher
from hyd_msgs_util.units import PA_PER_BAR
from hyd_msgs_util.valve_mode_params import valve_mode_param_defs
from hyd_msgs_util.valve_modes import (N_VALVES, ValveModeError, table_from_parameters,
                                       validate_pattern)

from .model_params import model_param_defs
from .plant_model import STATE_NAMES
from .rig_params import RigParamsError, from_mapping
from .simulator import InitialConditions, RigSimulator
from .sensors import SensorConfig

NODE_NAME = "plant_sim"
PHASE_TICKS = 20
"""Real time: ticks watched after start or reset to find the timer's phase (20 ms)."""
MAX_CATCH_UP = 1000
"""Real time: at most this many periods (1 s) are caught up in one late timer callback; a longer
stall (the process was suspended) slips the stamps instead, and the gap shows."""
CONFIG_FILES = ("rig_model.yaml", "valve_modes.yaml", REALTIME_CONFIG, "plant_sim.yaml")

SIM_PARAM_DEFS: tuple[ParamDef, ...] = (
    ParamDef("rate_hz", "sample and model step rate", "Hz", 10.0, 10000.0, read_only=True),
    ParamDef("lockstep", "advance one period per pump command answering the last sample",
             read_only=True, kind=bool),
    ParamDef("lockstep_resend_s", "lockstep: re-send the current sample after this long unanswered",
             "s", 0.01, 10.0),
    ParamDef("substeps", "integrator steps per period", "", 1, 100, read_only=True, kind=int),
    ParamDef("publish_ground_truth", "also publish the true state on /hyd/sim/ground_truth",
             read_only=True, kind=bool),
    *REALTIME_DEFS,
    ParamDef("initial.x", "initial piston position (at rest); applies at the next reset", "m", 0.0, 5.0),
    ParamDef("initial.p_l", "initial load pressure and setpoint; applies at the next reset",
             "Pa", 0.0, 315.0 * PA_PER_BAR),
    ParamDef("initial.p_b", "initial chamber B pressure (at most the valve cracking pressure)",
             "Pa", 1.0, 50.0 * PA_PER_BAR),
    ParamDef("initial.pattern", "valve pattern V0..V6 at start and after reset", kind=list,
             length=N_VALVES),
    ParamDef("sensors.seed", "noise stream seed (equal seeds repeat a run)", "", 0, 2**31 - 1,
             read_only=True, kind=int),
    ParamDef("sensors.encoder_step", "encoder resolution (0: unquantised)", "m", 0.0, 1.0e-3,
             read_only=True),
    ParamDef("sensors.encoder_raw_offset", "raw encoder reading at x = 0 (the rig's true offset)",
             "m", -10.0, 10.0, read_only=True),
    ParamDef("sensors.encoder_offset", "calibrated encoder offset subtracted from the raw reading",
             "m", -10.0, 10.0),
    ParamDef("sensors.pressure_noise_std", "pressure sensor noise (standard deviation)", "Pa",
             0.0, 10.0 * PA_PER_BAR),
    ParamDef("sensors.alpha_noise_std", "z_act sensor noise (standard deviation)", "m", 0.0, 1.0e-3),
    ParamDef("sensors.adc_quantisation", "round analogue channels to the 16-bit ADC step", kind=bool),
    ParamDef("sensors.measure_p_b", "publish p_B (false: as a rig without that sensor)",
             read_only=True, kind=bool),
    ParamDef("sensors.end_switch_band", "end switches are active within this distance of an end",
             "m", 0.0, 0.05),
)


def sensor_config(values: Mapping[str, Any], stroke: float) -> SensorConfig:
    return SensorConfig(
        encoder_step=values["sensors.encoder_step"],
        encoder_raw_offset=values["sensors.encoder_raw_offset"],
        encoder_offset=values["sensors.encoder_offset"],
        pressure_noise_std=values["sensors.pressure_noise_std"],
        alpha_noise_std=values["sensors.alpha_noise_std"],
        adc_quantisation=values["sensors.adc_quantisation"],
        measure_p_b=values["sensors.measure_p_b"],
        end_switch_band=values["sensors.end_switch_band"],
        stroke=stroke, seed=values["sensors.seed"])


def initial_conditions(values: Mapping[str, Any]) -> InitialConditions:
    return InitialConditions(x=values["initial.x"], p_l=values["initial.p_l"],
                             p_b=values["initial.p_b"], pattern=tuple(values["initial.pattern"]))


class SimulatorNode(Node):
    """Thin ROS shell around RigSimulator (see module docstring)."""

    def __init__(self, dds_io: bool = True, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process. dds_io=False leaves out the sample
        # topic and the actuator subscriptions: a subclass serves them another way (the virtual
        # rig over Modbus) and keeps parameters, reset, ground truth, /clock and diagnostics.
        super().__init__(NODE_NAME, **node_options)
        defs = (*model_param_defs(), *valve_mode_param_defs(), *SIM_PARAM_DEFS)
        self.params = ParameterBinder(self, defs, CONFIG_FILES, validate=self._validate,
                                      on_change=self._on_change)
        v = self.params.values
        self.prm = from_mapping(v)
        modes = table_from_parameters(v)
        rate = v["rate_hz"]
        self.period_ns = int(round(1e9 / rate))
        self.lockstep_mode: bool = v["lockstep"]
        self.sim = RigSimulator(self.prm, sensor_config(v, self.prm.stroke), modes,
                                initial_conditions(v), self.period_ns, v["substeps"])
        self.sim.reset(origin_ns=self._origin())

        self.pub_sample = (self.create_publisher(JointState, contract.SAMPLE.name, contract.SAMPLE.qos)
                           if dds_io else None)
        self.sample_batch = (SeriesPublisher(self, contract.SAMPLE_BATCH,
                                             self.sim.last_sample.channel_names(), self.period_ns)
                             if dds_io else None)
        self.truth_batch = (SeriesPublisher(self, contract.GROUND_TRUTH, STATE_NAMES, self.period_ns)
                            if v["publish_ground_truth"] else None)
        # lockstep: simulated time from the node that sends the samples (the virtual rig's go
        # out through the I/O bridge, which sends its /clock)
        self.pub_clock = ClockPublisher(self) if self.lockstep_mode and dds_io else None
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        if dds_io:
            self.create_subscription(JointState, contract.PUMP_VOLTAGE.name, self._on_pump,
                                     contract.PUMP_VOLTAGE.qos, raw=True)
            self.create_subscription(UInt8MultiArray, contract.VALVES.name, self._on_valves,
                                     contract.VALVES.qos)
            self.create_subscription(FluidPressure, contract.LOAD_PRESSURE.name, self._on_load,
                                     contract.LOAD_PRESSURE.qos)
        self.create_service(Trigger, contract.SIM_RESET_SERVICE, self._on_reset)

        self._resends = 0
        self._stale_commands = 0
        self._last_publish_wall = time.monotonic()
        self._diag_steps = 0
        self._diag_wall = time.monotonic()
        self._slipped = 0
        self._catch_ups = 0
        self._rephase = not self.lockstep_mode
        self._phase_ticks: list[int] = []   # tick times while the timer's phase is found [ns]
        if self.lockstep_mode:
            if dds_io:
                self.create_timer(v["lockstep_resend_s"] / 2.0, self._resend_if_unanswered)
        else:
            self.create_timer(1.0 / rate, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        # batches whose rows wait (a loop that stopped) go out after 0.1 s; wall clock, so that
        # it also fires while simulated time stands still
        self.create_timer(0.05, self._poll_batches, clock=SteadyClock(clock_type=ClockType.STEADY_TIME))
        if self.lockstep_mode:
            self._publish(self.sim.last_sample)  # starts the loop; in real time the first tick sends it
        self.get_logger().info(
            f"simulated rig up: {rate:g} Hz, {'lockstep' if self.lockstep_mode else 'real time'}, "
            f"x0 = {self.sim.initial.x * 1e3:.1f} mm, p_L = {self.sim.initial.p_l / PA_PER_BAR:.1f} bar, "
            f"{self.sim.describe_mode()}")

    # ------------------------------------------------------------------ parameters
    def _validate(self, v: Mapping[str, Any]) -> str:
        try:
            prm = from_mapping(v)
            table_from_parameters(v)
        except (RigParamsError, ValveModeError) as exc:
            return str(exc)
        if not 0.0 <= v["initial.x"] <= prm.stroke:
            return f"initial.x = {v['initial.x']} m is outside the stroke [0, {prm.stroke}] m"
        if v["initial.p_b"] > prm.cracking_pressure:
            return (f"initial.p_b = {v['initial.p_b']:.0f} Pa is above the valve cracking pressure "
                    f"{prm.cracking_pressure:.0f} Pa: chamber B would not be at rest")
        try:
            validate_pattern(v["initial.pattern"])
        except ValveModeError as exc:
            return f"initial.pattern: {exc}"
        return ""

    def _on_change(self, changed: dict[str, Any]) -> None:
        v = self.params.values
        if any(k.startswith("initial.") for k in changed):
            self.sim.initial = initial_conditions(v)
        if any(k.startswith("sensors.") for k in changed):
            self.sim.sensors.config = sensor_config(v, self.prm.stroke)

    # ------------------------------------------------------------------ commands
    def _on_pump(self, data: bytes) -> None:
        try:
            stamp_ns, u = messages.pump_voltage_from_bytes(data)
        except messages.MessageError as exc:
            self._refused(str(exc), "pump")
            stamp_ns, u = messages.stamp_of_bytes(data), None
        if self.lockstep_mode:
            # an answer to the current sample advances time even if its value is refused
            before = self.sim.counters.refused["pump"]
            sample = self.sim.lockstep(stamp_ns, self.sim.u if u is None else u)
            if sample is None:
                self._stale_commands += 1
                return
            if self.sim.counters.refused["pump"] != before:
                self._log_refusal(self.sim.counters.last_refusal)
            self._publish(sample)
        elif u is not None:
            reason = self.sim.command_pump(u)
            if reason:
                self._log_refusal(reason)

    def _on_valves(self, msg: UInt8MultiArray) -> None:
        reason = self.sim.command_valves(list(msg.data))
        if reason:
            self._log_refusal(reason)
            return
        self.get_logger().info(f"valves {self.sim.describe_mode()}")

    def _on_load(self, msg: FluidPressure) -> None:
        reason = self.sim.command_load(float(msg.fluid_pressure))
        if reason:
            self._log_refusal(reason)
            return
        self.get_logger().info(f"load pressure setpoint {msg.fluid_pressure / PA_PER_BAR:.2f} bar")

    def _refused(self, reason: str, kind: str) -> None:
        self.sim.counters.refused[kind] += 1
        self.sim.counters.last_refusal = reason
        self._log_refusal(reason)

    def _log_refusal(self, reason: str) -> None:
        self.get_logger().warning(f"command refused, last valid value holds: {reason}",
                                  throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ stepping and output
    def _origin(self) -> int:
        """Stamp origin: the clock now in real time, 0 in lockstep (simulated time)."""
        return 0 if self.lockstep_mode else self.get_clock().now().nanoseconds

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self._rephase:
            # After start or reset: find the timer's phase before the first sample goes out. A
            # tick comes at its scheduled time plus some lateness, never before it; the most
            # punctual of PHASE_TICKS ticks shows the schedule. (Taken from the first tick alone,
            # its lateness went into the grid: seen, 0.65 ms late -> every later tick looked
            # 0.9 periods late, and 3 % of them stepped twice.) The sampling instants go a
            # quarter period before the scheduled ticks, and the current sample is sent with
            # that stamp -- so consumers see one clock, not a reset stamp and then a second
            # change of phase. (Timer.time_until_next_call() does not follow the schedule under
            # the EventsExecutor.)
            self._phase_ticks.append(now)
            if len(self._phase_ticks) < PHASE_TICKS:
                return
            t0 = self._phase_ticks[0]
            early = min(t - t0 - i * self.period_ns for i, t in enumerate(self._phase_ticks))
            scheduled = t0 + early + (len(self._phase_ticks) - 1) * self.period_ns
            self._publish(self.sim.restamp(scheduled - self.period_ns // 4))
            self._rephase, self._phase_ticks = False, []
            return
        # Keep the plant locked to the wall clock: step every period that is due (a late timer
        # callback catches up), up to MAX_CATCH_UP; beyond that, slip and let the gap show.
        due = (now - self.sim.stamp_ns) // self.period_ns
        if due > MAX_CATCH_UP:
            self._slipped += due - MAX_CATCH_UP
            self.sim.slip(due - MAX_CATCH_UP)
            due = MAX_CATCH_UP
        if due > 1:
            self._catch_ups += due - 1
        for _ in range(due):
            self._publish(self.sim.step())

    def _resend_if_unanswered(self) -> None:
        if time.monotonic() - self._last_publish_wall >= self.params["lockstep_resend_s"]:
            self._resends += 1
            self._publish(self.sim.last_sample)

    def _publish(self, sample) -> None:
        """Send the sample (and its clock and true state) out; a subclass may add its own way."""
        if not self.context.ok():
            return  # shutting down (a signal): publishers are going away
        if self.pub_clock is not None:
            self.pub_clock.tick(sample.stamp_ns)
        if self.pub_sample is not None:
            self.pub_sample.publish(messages.sample_bytes(sample))
            self.sample_batch.add(sample.stamp_ns, sample.values())
        if self.truth_batch is not None:
            self.truth_batch.add(sample.stamp_ns, self.sim.truth())
        self._last_publish_wall = time.monotonic()
        self._diag_steps += 1

    def _poll_batches(self) -> None:
        for batch in (self.sample_batch, self.truth_batch):
            if batch is not None:
                batch.poll()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.sim.reset(origin_ns=self._origin())
        if self.lockstep_mode:
            self._publish(self.sim.last_sample)  # restarts the loop
        else:
            self._rephase = True  # the reset state goes out on the timer's phase (_tick)
            self._phase_ticks = []
        response.success = True
        response.message = (f"reset to x = {self.sim.initial.x:.4f} m, p_L = "
                            f"{self.sim.initial.p_l / PA_PER_BAR:.2f} bar, {self.sim.describe_mode()}")
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        rate = self._diag_steps / max(now - self._diag_wall, 1e-9)
        self._diag_steps, self._diag_wall = 0, now
        sim = self.sim
        truth = dict(zip(STATE_NAMES, sim.truth()))
        c = sim.counters
        level = diagnostics.OK
        message = sim.describe_mode()
        if sim.mode is None:
            level, message = diagnostics.WARN, message
        refused = sum(c.refused.values())
        if refused:
            level = max(level, diagnostics.WARN)
            message += f"; {refused} command(s) refused, last: {c.last_refusal}"
        values = {
            "mode": sim.mode.number if sim.mode else 0,
            "sim_time_s": sim.time_ns * 1e-9,
            "steps": sim.step_count,
            "publish_rate_hz": rate,
            "pump_voltage_v": sim.u,
            "load_setpoint_pa": sim.plant.p_l_setpoint,
            "x_m": truth["x"], "v_m_s": truth["v"],
            "p_a_pa": truth["p_A"], "p_b_pa": truth["p_B"], "p_l_pa": truth["p_L"],
            "pump_commands": c.accepted["pump"], "refused_pump": c.refused["pump"],
            "refused_valves": c.refused["valves"], "refused_load": c.refused["load"],
            "last_refusal": c.last_refusal,
            "lockstep_resends": self._resends, "lockstep_stale_commands": self._stale_commands,
            "late_periods_caught_up": self._catch_ups, "periods_slipped": self._slipped,
        }
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: simulated rig", level, message, values,
                               hardware_id="simulated rig")))


def main(args=None) -> int:
    return run_node(SimulatorNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
