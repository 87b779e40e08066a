"""ROS node `pid_controller`: the PID baseline, in place of the backstepping controller.

    ros2 run hyd_backstepping pid_controller --ros-args -p tuning.file:=log/identification/result.yaml

The same shell as the backstepping controller (pump_command_node.py around control/loop.py): a
sample answered with the pump voltage stamped like it, paired with the reference of the same
stamp, the same safe states (stale or missing samples or references, non-finite values: 0 V and
a fault) and diagnostics.
The law is pid.py: derivative on the measurement through a Td/N filter, back-calculation anti-
windup. Gains `gains.kp` [V/m], `gains.ti` [s] (0: no integral action) and `gains.td` [s] are live
parameters. `tuning.file` (a relay identification result) with `tuning.kind` (P, PI, PD, PID) and
`tuning.position` [m] gives the Ziegler-Nichols gains identified nearest to that position: read at
start-up, and again on /hyd/pid/load_tuning (std_srvs/Trigger), which sets the gains parameters.
Run one controller at a time: both publish /hyd/control/pump_voltage.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from hyd_msgs_util import contract
from hyd_msgs_util.loop_params import LOOP_CONFIG, REALTIME_CONFIG
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.units import S_PER_NS

from hyd_backstepping.identification import result as result_file
from hyd_backstepping.nodes.pump_command_node import (TRACKING_DEFS, PumpCommandNode, PumpCommandRole,
                                                       tracking_report)
from hyd_backstepping.control.loop import PumpCommandLoop
from hyd_backstepping.control.pid import PidController, PidSettings, check_gains
from hyd_backstepping.identification.relay import ZIEGLER_NICHOLS, PidGains

NODE_NAME = contract.PID_NODE
LOAD_TUNING_SERVICE = contract.PID_LOAD_TUNING_SERVICE

PID_DEFS = (
    ParamDef("gains.kp", "proportional gain Kp", "V/m", 0.0, 1e7),
    ParamDef("gains.ti", "integral time Ti (0: no integral action)", "s", 0.0, 1000.0),
    ParamDef("gains.td", "derivative time Td (on the measurement)", "s", 0.0, 10.0),
    ParamDef("derivative_n", "derivative filter: time constant Td / N", "", 1.0, 1000.0),
    ParamDef("tuning.file", "relay identification result to take Z-N gains from ('' = none)",
             kind=str),
    ParamDef("tuning.kind", "Ziegler-Nichols controller type", kind=str,
             choices=tuple(ZIEGLER_NICHOLS)),
    ParamDef("tuning.position", "take the gains identified nearest to this position", "m",
             -1.0, 1.0),
    *TRACKING_DEFS,
)


def gains_of(v: Mapping[str, Any]) -> PidGains:
    ti = v["gains.ti"]
    return PidGains("PID", v["gains.kp"], math.inf if ti == 0.0 else ti, v["gains.td"])


class PidRole(PumpCommandRole):
    """The PID law on the pump-command shell (pump_command_node.py), with its load-tuning service."""

    node_name = NODE_NAME
    label = "PID position control"
    param_defs = PID_DEFS
    config_files = (LOOP_CONFIG, REALTIME_CONFIG, "pid.yaml")

    def validate(self, v: Mapping[str, Any]) -> str:
        try:
            check_gains(gains_of(v))
        except ValueError as exc:
            return str(exc)
        return ""

    def build(self, node: PumpCommandNode) -> PidController:
        """The gains of `tuning.file` (if any) become the gains parameters first, then the law is
        built from the parameters."""
        self.node, self.params = node, node.params
        self.tuned_from = ""
        if self.params["tuning.file"]:
            try:
                overrides, source = self._tuning()
            except result_file.ResultFileError as exc:
                raise StartupError(f"tuning.file: {exc}") from exc
            bad = self._set(overrides)
            if bad:
                raise StartupError(f"tuning.file: gains refused: {bad}")
            self.tuned_from = source
        self.ctrl = PidController(PidSettings(gains_of(self.params.values),
                                              self.params["derivative_n"]), node.period_ns * S_PER_NS)
        node.create_service(Trigger, LOAD_TUNING_SERVICE, self._on_load_tuning)
        return self.ctrl

    def _tuning(self) -> tuple[dict, str]:
        v = self.params.values
        data = result_file.load(v["tuning.file"])
        gains, at = result_file.gains_at(data, v["tuning.kind"], v["tuning.position"])
        return (result_file.as_ros_gains(gains),
                f"{v['tuning.kind']} by Ziegler-Nichols, identified at {at * 1e3:.1f} mm")

    def _set(self, overrides: Mapping[str, Any]) -> str:
        """Set the parameters `overrides`; '' or the reasons of the refusal."""
        results = self.node.set_parameters([Parameter(k, value=val) for k, val in overrides.items()])
        return "; ".join(r.reason for r in results if not r.successful)

    def describe(self) -> str:
        g = gains_of(self.params.values)
        return (f"PID controller up: {self.params['rate_hz']:g} Hz, Kp={g.kp:g} V/m Ti={g.ti:g} s "
                f"Td={g.td:g} s" + (f" ({self.tuned_from})" if self.tuned_from else ""))

    def report(self, loop: PumpCommandLoop) -> tuple[int, str, dict[str, Any]]:
        g = self.ctrl.s.gains
        return tracking_report(loop, {"gain_kp": g.kp, "gain_ti": g.ti, "gain_td": g.td,
                                      "tuned_from": self.tuned_from})

    def on_change(self, changed: dict[str, Any]) -> None:
        if any(k.startswith("gains.") for k in changed):
            self.ctrl.set_gains(gains_of(self.params.values))
        if "derivative_n" in changed:
            self.ctrl.s = PidSettings(self.ctrl.s.gains, self.params["derivative_n"],
                                      self.ctrl.s.u_limit)

    def _on_load_tuning(self, request, response):
        try:
            overrides, source = self._tuning()
        except result_file.ResultFileError as exc:
            response.success, response.message = False, str(exc)
            return response
        bad = self._set(overrides)
        if bad:
            response.success, response.message = False, bad
            return response
        self.tuned_from = source
        response.success = True
        response.message = (f"gains {', '.join(f'{k}={val:g}' for k, val in overrides.items())} "
                            f"({source})")
        self.node.get_logger().info(response.message)
        return response


def PidNode(**node_options) -> PumpCommandNode:  # noqa: N802 -- built like a node class
    """The `pid_controller` node."""
    return PumpCommandNode(PidRole(), **node_options)


def main(args=None) -> int:
    return run_node(PidNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
