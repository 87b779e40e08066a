"""The simulated rig's ROS side that the simulator node and the virtual rig share (node `plant_sim`).

`SimulatedRig` is composed by both nodes; each adds its own way to the actuator commands and the
samples (DDS topics: simulator_node.py; a Modbus server: hyd_io_bridge.virtual_rig). It holds:
- the parameters (simulator_params: names, defaults, ranges, read-only-ness, their checks, and
  rule 7's guard of MOVES_THE_RIG);
- the core: a RigSimulator, its RealTimeStepper (real time: a wall-clock timer at `rate_hz`) and
  its ActuatorEdge (rule 3: the pump command's age, judged every tick; the node feeds it), and
  in lockstep its LockstepPacer (`lockstep_speed`: paced to real time, or as fast as answered);
- the selector's state from /hyd/safety/state (rig_edge.SelectorWatch) and the reset service
  /hyd/sim/reset, refused unless the selector holds the rig;
- the true state in batches on /hyd/sim/ground_truth (if `publish_ground_truth`) and the
  diagnostics at 1 Hz (and at once for an actuator timeout).
Every sample produced goes out through `publish`, which hands it to the node's `emit` first.
`lock` (the virtual rig's: its Modbus thread steps the plant too) is held around every tick and
reset; the node holds it around its own accesses.
"""
from __future__ import annotations

import contextlib
import time
from typing import Any, Callable, ContextManager, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock as SteadyClock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics, realtime
from hyd_msgs_util.ros_params import ParameterBinder
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.selector_state import HELD_AFTER_RESET, RIG_RUNS, SelectorWatch, state_from_status
from hyd_msgs_util.series_publisher import SeriesPublisher
from hyd_msgs_util.units import PA_PER_BAR, S_PER_NS
from hyd_msgs_util.valve_modes import ALL_STOP_MODE

from .lockstep_pacer import LockstepPacer
from .plant_model import STATE_NAMES
from .realtime_stepper import RealTimeStepper
from .rig_edge import ActuatorEdge
from .simulator_params import (CONFIG_FILES, NODE_NAME, initial_conditions, make_simulator,
                               moving_params_refusal, param_defs, period_ns, sensor_config,
                               values_problem)

STALL_WARN_PERIODS = 50
"""A tick that has this many periods to step at once (50 ms at 1 kHz) is logged: the process was
held up that long, and whatever waits on its samples (a Modbus client, a watchdog) waited too."""
MOVES = "reset, initial.x, encoder offset"
"""What rule 7 guards here, for the log line."""


class SimulatedRig:
    """Parameters, core, safety edge, reset, ground truth and diagnostics of `node` (see module
    docstring); `emit(sample)` is the node's own output of each sample."""

    def __init__(self, node: Node, emit: Callable[[MeasuredSample], None],
                 lock: Optional[ContextManager] = None,
                 release: Optional[Callable[[int, Optional[float]], None]] = None):
        """`release(stamp_ns, u)`: the node's lockstep answer, given one kept while held after a
        reset (hold_after_reset); None: this node's lockstep does not hold after a reset."""
        self.node = node
        self._emit = emit
        self._release = release
        self.held = False
        """Lockstep, after a reset, until the selector runs: answers are kept, not stepped."""
        self.kept: Optional[tuple[int, Optional[float]]] = None
        """The newest answer (stamp [ns], u [V] or None if refused) kept while held."""
        self.lock = lock if lock is not None else contextlib.nullcontext()
        self.selector = SelectorWatch(MOVES)   # before the binder: its checks read it
        self.params: Optional[ParameterBinder] = None
        self.params = ParameterBinder(node, param_defs(), CONFIG_FILES, validate=self._validate,
                                      on_change=self._on_change)
        v = self.params.values
        self.lockstep: bool = v["lockstep"]
        self.period_ns = period_ns(v)
        self.sim = make_simulator(v)
        self.sim.reset(origin_ns=self._origin())
        self.stepper = RealTimeStepper(self.sim)
        self.pacer = LockstepPacer(self.period_ns * 1e-9,
                                   v["lockstep_speed"] if self.lockstep else 0.0)
        self.edge = ActuatorEdge(self.sim, v["actuator_timeout_s"],
                                 self.sim.modes.mode(ALL_STOP_MODE).pattern)
        self.truth_batch = (SeriesPublisher(node, contract.GROUND_TRUTH, STATE_NAMES, self.period_ns)
                            if v["publish_ground_truth"] else None)
        self.batches: list[SeriesPublisher] = [b for b in (self.truth_batch,) if b is not None]
        """Polled every 50 ms: a node adds its own batches."""
        self.pub_diag = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        node.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name,
                                 self._on_safety_state, contract.SAFETY_STATE.qos)
        node.create_service(Trigger, contract.SIM_RESET_SERVICE, self._on_reset)
        self.resends = 0          # lockstep: samples sent again unanswered (the node counts)
        self.stale_commands = 0   # lockstep: commands answering another sample (the node counts)
        self.last_publish_wall = time.monotonic()
        self._paced_stamp_ns: Optional[int] = None
        self._diag_steps = 0
        self._diag_wall = time.monotonic()
        if not self.lockstep:
            node.create_timer(1.0 / v["rate_hz"], self._tick)
        node.create_timer(1.0, self.publish_diagnostics)
        # batches whose rows wait (a loop that stopped) go out after 0.1 s; wall clock, so that
        # it also fires while simulated time stands still
        node.create_timer(0.05, self._poll_batches, clock=SteadyClock(clock_type=ClockType.STEADY_TIME))

    def start(self) -> None:
        """Once the node's own output is set up: in lockstep the first sample goes out (it starts
        the loop; in real time the first tick sends it), and the node says it is up."""
        if self.lockstep:
            self.publish(self.sim.last_sample)
        rate = self.params["rate_hz"]
        self.node.get_logger().info(
            f"simulated rig up: {rate:g} Hz, {'lockstep' if self.lockstep else 'real time'}, "
            f"x0 = {self.sim.initial.x * 1e3:.1f} mm, p_L = {self.sim.initial.p_l / PA_PER_BAR:.1f} bar, "
            f"{self.sim.describe_mode()}")

    # ------------------------------------------------------------------ parameters
    def _validate(self, v: Mapping[str, Any]) -> str:
        problem = values_problem(v)
        if problem:
            return problem  # a value that is wrong anyway is refused for that, not for rule 7
        current = self.params.values if self.params is not None else None
        return moving_params_refusal(v, current, self.selector.state)

    def _on_change(self, changed: dict[str, Any]) -> None:
        v = self.params.values
        if any(k.startswith("initial.") for k in changed):
            self.sim.initial = initial_conditions(v)
        if any(k.startswith("sensors.") for k in changed):
            self.sim.sensors.config = sensor_config(v, self.sim.prm.stroke)

    # ------------------------------------------------------------------ stepping and output
    def _origin(self) -> int:
        """Stamp origin: the clock now in real time, 0 in lockstep (simulated time)."""
        return 0 if self.lockstep else self.node.get_clock().now().nanoseconds

    def _tick(self) -> None:
        with self.lock:
            if self.edge.check(time.monotonic()):
                self.node.get_logger().error(f"actuator timeout: {self.edge.age.cause}")
                self.publish_diagnostics(event=True)
            slipped = self.stepper.slipped
            n = self.stepper.tick(self.node.get_clock().now().nanoseconds, self.publish)
        n += self.stepper.slipped - slipped
        if n >= STALL_WARN_PERIODS:
            self.node.get_logger().warning(
                f"held up: {n} periods due at one tick ({n * self.sim.period_ns / 1e6:.0f} ms "
                f"without a step)", throttle_duration_sec=1.0)

    def publish(self, sample: MeasuredSample) -> None:
        """Send a sample out: the node's way (`emit`), then its true state."""
        if not self.node.context.ok():
            return  # shutting down (a signal): publishers are going away
        if self.pacer.paced and sample.stamp_ns != self._paced_stamp_ns:
            # paced lockstep: a new sample no sooner than its period of wall time after the
            # last (a re-send of the same sample goes at once)
            self._paced_stamp_ns = sample.stamp_ns
            delay = self.pacer.delay_s(time.monotonic())
            if delay > 0.0:
                time.sleep(delay)
        self._emit(sample)
        if self.truth_batch is not None:
            self.truth_batch.add(sample.stamp_ns, self.sim.truth())
        self.last_publish_wall = time.monotonic()
        self._diag_steps += 1

    def _poll_batches(self) -> None:
        for batch in self.batches:
            batch.poll()

    # ------------------------------------------------------------------ rule 7, reset
    def _on_safety_state(self, msg: DiagnosticStatus) -> None:
        level, line = self.selector.update(state_from_status(msg))
        if level == "warning":
            self.node.get_logger().warning(line, throttle_duration_sec=1.0)
        elif level:
            self.node.get_logger().info(line)
        if self.held and self.selector_runs():
            self.held, kept = False, self.kept
            if kept is not None and kept[0] == self.sim.last_sample.stamp_ns:
                self._release(*kept)   # the answer that came before this state did

    def selector_runs(self) -> bool:
        """The selector's newest state has it running the rig (not idle, not latched, heard)."""
        return self.selector.refusal().startswith(RIG_RUNS)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self.lock:
            reason = self.selector.refusal()
            if reason:
                response.success = False
                response.message = f"reset refused: {reason}"
                self.node.get_logger().warning(response.message)
                return response
            self.sim.reset(origin_ns=self._origin())
            if self.lockstep:
                self.pacer.restart()
                self._paced_stamp_ns = None
                # held (a node that can): no period passes until the selector runs, so a run's
                # first period after a reset does not hang on when the operator's requests came
                self.held, self.kept = self._release is not None, None
                self.publish(self.sim.last_sample)  # restarts the loop
            else:
                self.stepper.rephase()  # the reset state goes out on the timer's phase
            response.success = True
            response.message = (f"reset to x = {self.sim.initial.x:.4f} m, p_L = "
                                f"{self.sim.initial.p_l / PA_PER_BAR:.2f} bar, {self.sim.describe_mode()}"
                                + (f"; {HELD_AFTER_RESET}" if self.held else ""))
            self.node.get_logger().info(response.message)
            return response

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self, event: bool = False) -> None:
        """The 1 Hz report; `event`: sent at once for an event (an actuator timeout) -- the
        rate window of the 1 Hz report goes on."""
        now = time.monotonic()
        rate = self._diag_steps / max(now - self._diag_wall, 1e-9)
        if not event:
            self._diag_steps, self._diag_wall = 0, now
        level, message = self._level_and_message()
        self.pub_diag.publish(diagnostics.array(
            self.node.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: simulated rig", level, message,
                               self._diagnostic_values(rate), hardware_id="simulated rig")))

    def _level_and_message(self) -> tuple[int, str]:
        sim, c, age = self.sim, self.sim.counters, self.edge.age
        level, message = diagnostics.OK, sim.describe_mode()
        if sim.mode is None:
            level = diagnostics.WARN
        refused = sum(c.refused.values())
        if refused:
            level = max(level, diagnostics.WARN)
            message += f"; {refused} command(s) refused, last: {c.last_refusal}"
        if age.timed_out:
            level, message = diagnostics.ERROR, f"actuator timeout: {age.cause}; {message}"
        return level, message

    def _diagnostic_values(self, rate_hz: float) -> dict[str, Any]:
        sim, c, age = self.sim, self.sim.counters, self.edge.age
        truth = dict(zip(STATE_NAMES, sim.truth()))
        return {
            "mode": sim.mode.number if sim.mode else 0,
            "sim_time_s": sim.time_ns * S_PER_NS,
            "steps": sim.step_count,
            "publish_rate_hz": rate_hz,
            "pump_voltage_v": sim.u,
            "load_setpoint_pa": sim.plant.p_l_setpoint,
            "x_m": truth["x"], "v_m_s": truth["v"],
            "p_a_pa": truth["p_A"], "p_b_pa": truth["p_B"], "p_l_pa": truth["p_L"],
            **realtime.diagnostic_values(),
            "pump_commands": c.accepted["pump"], "refused_pump": c.refused["pump"],
            "refused_valves": c.refused["valves"], "refused_load": c.refused["load"],
            "last_refusal": c.last_refusal,
            "lockstep_resends": self.resends, "lockstep_stale_commands": self.stale_commands,
            "lockstep_lag_given_up_s": self.pacer.given_up_s,
            "late_periods_caught_up": self.stepper.catch_ups,
            "periods_slipped": self.stepper.slipped,
            "actuator_timeout_active": age.timed_out, "actuator_timeouts": age.count,
            "actuator_timeout_cause": age.cause,
            "actuator_timeout_stamp_ns": self.edge.timeout_stamp_ns or 0,
            "selector_state": self.selector.state.describe(),
        }
