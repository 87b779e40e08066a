"""ROS node `scripted_input`: drives the rig open loop with a scripted pump voltage, printing what it does.

    ros2 run hyd_plant_sim scripted_input

Sets the valve mode and the load pressure (latched topics), then answers every measured sample with
the voltage of the current script segment, stamped with the sample's stamp -- so it drives the
simulator in real time and in lockstep alike. Time is taken from the sample stamps. Prints the
state every `print_period_s` and a summary at the end, then exits. Parameters:
config/scripted_input.yaml.
"""
from __future__ import annotations

from typing import Any, Mapping

from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray

from hyd_msgs_util import contract, messages
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.units import PA_PER_BAR, S_PER_NS
from hyd_msgs_util.valve_mode_params import valve_mode_param_defs
from hyd_msgs_util.valve_modes import table_from_parameters

from .script_profile import VoltageScript

NODE_NAME = contract.SCRIPTED_INPUT_NODE
CONFIG_FILES = ("valve_modes.yaml", "scripted_input.yaml")

PARAM_DEFS = (
    ParamDef("mode", "working mode during the script (1..5)", "", 1, 5, read_only=True, kind=int),
    ParamDef("final_mode", "working mode set when the script ends", "", 1, 5, read_only=True, kind=int),
    ParamDef("load_pressure", "load pressure setpoint", "Pa", 0.0, 250.0 * PA_PER_BAR, read_only=True),
    ParamDef("segment_durations", "duration of each script segment", "s", read_only=True,
             kind=list, item=float),
    ParamDef("segment_voltages", "pump voltage of each script segment", "V", read_only=True,
             kind=list, item=float),
    ParamDef("print_period_s", "print the state this often (sample time)", "s", 0.01, 60.0),
)


class ScriptedInputNode(Node):
    def __init__(self, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, (*valve_mode_param_defs(), *PARAM_DEFS), CONFIG_FILES,
                                      validate=_validate)
        v = self.params.values
        self.modes = table_from_parameters(v)
        self.script = VoltageScript(v["segment_durations"], v["segment_voltages"])
        self.done = Future()
        self.pub_u = self.create_publisher(JointState, contract.PUMP_VOLTAGE.name,
                                           contract.PUMP_VOLTAGE.qos)
        self.pub_valves = self.create_publisher(UInt8MultiArray, contract.VALVES.name,
                                                contract.VALVES.qos)
        self.pub_load = self.create_publisher(FluidPressure, contract.LOAD_PRESSURE.name,
                                              contract.LOAD_PRESSURE.qos)
        self.create_subscription(JointState, contract.SAMPLE.name, self._on_sample,
                                 contract.SAMPLE.qos)
        mode = self.modes.mode(v["mode"])
        self.pub_valves.publish(messages.valves_msg(mode.pattern))
        self.pub_load.publish(messages.load_pressure_msg(v["load_pressure"]))
        self._t0_ns: int | None = None
        self._next_print = 0.0
        self._first = None
        self._last = None
        self._last_stamp = -1
        print(f"scripted input: mode {mode.number} ({mode.name}), load "
              f"{v['load_pressure'] / PA_PER_BAR:.1f} bar, script "
              + ", ".join(f"{d:g} s at {u:+g} V" for d, u in self.script.segments)
              + f" ({self.script.duration:g} s)", flush=True)

    def _on_sample(self, msg: JointState) -> None:
        try:
            s = messages.sample_from_msg(msg)
        except messages.MessageError as exc:
            self.get_logger().warning(f"ignoring sample: {exc}", throttle_duration_sec=1.0)
            return
        if s.stamp_ns < self._last_stamp:
            return  # older than one already answered
        if self._t0_ns is None:
            self._t0_ns = s.stamp_ns
            self._first = s
        t = (s.stamp_ns - self._t0_ns) * S_PER_NS
        u = self.script.voltage(t)
        self.pub_u.publish(messages.pump_voltage_msg(u, s.stamp_ns))
        if s.stamp_ns == self._last_stamp:
            return  # a re-sent sample: answered again, but printed once
        self._last_stamp = s.stamp_ns
        self._last = s
        if t >= self._next_print:
            self._next_print += self.params["print_period_s"]
            p_b = "  n/a " if s.p_b is None else f"{s.p_b / PA_PER_BAR:6.2f}"
            print(f"t={t:6.2f} s  u={u:+6.2f} V  x={s.x * 1e3:8.3f} mm  p_A={s.p_a / PA_PER_BAR:6.2f} "
                  f"p_B={p_b} p_L={s.p_l / PA_PER_BAR:6.2f} bar  alpha={s.alpha * 1e3:6.3f} mm"
                  f"{'  LEFT END' if s.end_left else ''}{'  RIGHT END' if s.end_right else ''}",
                  flush=True)
        if t >= self.script.duration and not self.done.done():
            final = self.modes.mode(self.params["final_mode"])
            self.pub_valves.publish(messages.valves_msg(final.pattern))
            moved = (s.x - self._first.x) * 1e3
            print(f"script done after {t:.2f} s: moved {moved:+.3f} mm "
                  f"({self._first.x * 1e3:.3f} -> {s.x * 1e3:.3f} mm); valves set to mode "
                  f"{final.number} ({final.name})", flush=True)
            self.done.set_result(True)


def _validate(v: Mapping[str, Any]) -> str:
    try:
        VoltageScript(v["segment_durations"], v["segment_voltages"])
    except ValueError as exc:
        return str(exc)
    return ""


def main(args=None) -> int:
    return run_node(ScriptedInputNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
