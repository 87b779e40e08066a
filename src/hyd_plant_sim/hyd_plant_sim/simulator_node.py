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
  (a best-effort sample may be lost). After a reset it holds while the selector holds the rig:
  an answer is kept, not stepped, until the selector's state says it runs (SimulatedRig.held;
  the reset reply says so: HELD_AFTER_RESET), so no period of a run depends on when the
  operator's requests came.
- Real time: the pump command has an age limit of its own (`actuator_timeout_s`, read-only;
  rule 3 of issue 12: a dead selector leaves no voltage on the outputs). A valid pump command
  older than that on the steady clock -- the selector died or froze -- puts the pump at 0 V and
  the valves in mode 2 (the pattern from valve_modes.yaml; the load setpoint stays), logged once
  as an error and reported on /diagnostics (count, cause) at once; the next valid pump command
  clears it, with the newest valve pattern the selector sent. Before the first pump command
  nothing is judged (the pump is at its power-up 0 V). Inactive in lockstep: the plant does not
  advance without a command there.
Service /hyd/sim/reset (std_srvs/Trigger) restores the initial state. Diagnostics at 1 Hz.
Rule 7 of issue 12 (things that move the rig are refused while it runs): the reset and writes of
`initial.x` and `sensors.encoder_offset` are refused, with the reason, unless the selector --
heard on /hyd/safety/state -- is in mode 2 (not returning) or has an all-stop latched; no state
heard, or a malformed one, refuses (hyd_msgs_util.selector_state).
All parameters: config/plant_sim.yaml, rig_model.yaml, valve_modes.yaml (simulator_params).
What the virtual rig shares with this node -- parameters, core, rule 3 and 7, reset, ground truth,
diagnostics -- is simulator_shell.SimulatedRig; this node adds the DDS sample and actuator topics,
/clock and the lockstep re-sends.
"""
from __future__ import annotations

import time
from typing import Optional

from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray

from hyd_msgs_util import contract, messages
from hyd_msgs_util.actuator_topics import subscribe_actuator_topics
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.series_publisher import ClockPublisher, SeriesPublisher
from hyd_msgs_util.units import PA_PER_BAR

from .simulator_params import NODE_NAME
from .simulator_shell import SimulatedRig


class SimulatorNode(Node):
    """Thin ROS shell: SimulatedRig plus the DDS sample and actuator topics (module docstring)."""

    def __init__(self, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process
        super().__init__(NODE_NAME, **node_options)
        self.rig = SimulatedRig(self, self._emit, release=self._lockstep_answer)
        self.sim = self.rig.sim
        self.pub_sample = self.create_publisher(JointState, contract.SAMPLE.name, contract.SAMPLE.qos)
        self.sample_batch = SeriesPublisher(self, contract.SAMPLE_BATCH,
                                            self.sim.last_sample.channel_names(), self.rig.period_ns)
        self.rig.batches.append(self.sample_batch)
        # lockstep: simulated time from the node that sends the samples
        self.pub_clock = ClockPublisher(self) if self.rig.lockstep else None
        subscribe_actuator_topics(self, self._on_pump, self._on_valves, self._on_load)
        if self.rig.lockstep:
            self.create_timer(self.rig.params["lockstep_resend_s"] / 2.0, self._resend_if_unanswered)
        self.rig.start()

    # ------------------------------------------------------------------ commands
    def _on_pump(self, data: bytes) -> None:
        try:
            stamp_ns, u = messages.pump_voltage_from_bytes(data)
        except messages.MessageError as exc:
            self._refused(str(exc), "pump")
            stamp_ns, u = messages.stamp_of_bytes(data), None
        if self.rig.lockstep:
            if self.rig.held and not self.rig.selector_runs():
                self.rig.kept = (stamp_ns, u)   # stepped once the selector runs
                return
            self.rig.held = False
            self._lockstep_answer(stamp_ns, u)
        elif u is not None:
            reason, fresh_again = self.rig.edge.pump(u, time.monotonic())
            if reason:
                self._log_refusal(reason)
            elif fresh_again:
                # the selector commands again: it decides (its newest pattern applies again)
                self.get_logger().warning(
                    f"fresh pump commands again after the actuator timeout: {u:+.3f} V, "
                    f"{self.sim.describe_mode()}")

    def _lockstep_answer(self, stamp_ns: int, u: Optional[float]) -> None:
        # an answer to the current sample advances time even if its value is refused (None)
        before = self.sim.counters.refused["pump"]
        sample = self.sim.lockstep(stamp_ns, self.sim.u if u is None else u)
        if sample is None:
            self.rig.stale_commands += 1
            return
        if self.sim.counters.refused["pump"] != before:
            self._log_refusal(self.sim.counters.last_refusal)
        self.rig.publish(sample)

    def _on_valves(self, msg: UInt8MultiArray) -> None:
        reason, held = self.rig.edge.valves(msg.data)
        if held:
            pattern = self.rig.edge.commanded_pattern
            self.get_logger().info(f"valves {''.join(map(str, pattern))} received: held in mode 2 "
                                   "until fresh pump commands come")
        elif reason:
            self._log_refusal(reason)
        else:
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

    # ------------------------------------------------------------------ output
    def _resend_if_unanswered(self) -> None:
        if time.monotonic() - self.rig.last_publish_wall >= self.rig.params["lockstep_resend_s"]:
            self.rig.resends += 1
            self.rig.publish(self.sim.last_sample)

    def _emit(self, sample: MeasuredSample) -> None:
        """The sample (and in lockstep its clock) on the DDS topics."""
        if self.pub_clock is not None:
            self.pub_clock.tick(sample.stamp_ns)
        self.pub_sample.publish(messages.sample_bytes(sample))
        self.sample_batch.add(sample.stamp_ns, sample.values())


def main(args=None) -> int:
    return run_node(SimulatorNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
