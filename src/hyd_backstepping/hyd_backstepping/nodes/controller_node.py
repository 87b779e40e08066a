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
A stamp earlier than the last one (simulator reset) restarts the observers. The shell (subscriptions,
publishers, watchdog, diagnostics) is pump_command_node.py's, the decisions control/loop.py's; this
module brings the parameters and the law (`BacksteppingRole`).
Gains `gains.*` (k1..k5, rho1..rho5, kf3..kf5) are live parameters: a change ramps in over
`gain_ramp_s`, so the output does not jump. Diagnostics (1 Hz) carry the tracking error
x_c - x_d (running max and RMS since the last trajectory start) and the fault state.
"""
from __future__ import annotations

from typing import Any, Mapping

from hyd_msgs_util import contract
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import LOOP_CONFIG, REALTIME_CONFIG
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.units import S_PER_NS
from hyd_plant_sim.model_params import model_param_defs
from hyd_plant_sim.rig_params import from_mapping

from hyd_backstepping.control.backstepping import (GAIN_NAMES, BacksteppingController,
                                                   ObserverSettings, gains_from_mapping)
from hyd_backstepping.control.estimators import VELOCITY_SOURCES
from hyd_backstepping.control.loop import PumpCommandLoop
from hyd_backstepping.nodes.pump_command_node import (TRACKING_DEFS, PumpCommandNode, PumpCommandRole,
                                                       tracking_report)

NODE_NAME = contract.BACKSTEPPING_NODE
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

PARAM_DEFS = (
    *GAIN_DEFS,
    ParamDef("gain_ramp_s", "gain changes ramp in over this time", "s", 0.0, 10.0),
    *TRACKING_DEFS,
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


class BacksteppingRole(PumpCommandRole):
    """The backstepping law on the pump-command shell (pump_command_node.py)."""

    node_name = NODE_NAME
    label = "position control"
    param_defs = (*model_param_defs(), *PARAM_DEFS)
    config_files = CONFIG_FILES

    def validate(self, v: Mapping[str, Any]) -> str:
        return _validate(v)

    def build(self, node: PumpCommandNode) -> BacksteppingController:
        self.params = node.params
        v = node.params.values
        obs = ObserverSettings(
            velocity_source=v["observer.velocity_source"], bandwidth=v["observer.bandwidth"],
            bias_bandwidth=v["observer.bias_bandwidth"], derivative_k=v["observer.derivative_k"],
            alpha_noise=v["observer.alpha_noise"], input_noise=v["observer.input_noise"],
            p_b_source=v["observer.p_b_source"])
        self.ctrl = BacksteppingController(from_mapping(v), gains_from_mapping(v),
                                           node.period_ns * S_PER_NS, obs)
        return self.ctrl

    def on_change(self, changed: dict[str, Any]) -> None:
        if any(k.startswith("gains.") for k in changed):
            self.ctrl.set_gains(gains_from_mapping(self.params.values), self.params["gain_ramp_s"])

    def describe(self) -> str:
        v = self.params.values
        return (f"backstepping controller up: {v['rate_hz']:g} Hz, velocity from "
                f"{v['observer.velocity_source']}, k1={v['gains.k1']:g} k2={v['gains.k2']:g} "
                f"k3={v['gains.k3']:g}")

    def report(self, loop: PumpCommandLoop) -> tuple[int, str, dict[str, Any]]:
        g = self.ctrl.gains
        return tracking_report(loop, {f"gain_{n}": getattr(g, n)
                                      for n in ("k1", "k2", "k3", "k4", "k5")})


def _validate(v: Mapping[str, Any]) -> str:
    period = 1.0 / v["rate_hz"]
    for n in ("kf3", "kf4", "kf5"):
        if v[f"gains.{n}"] * period > 1.0:
            return (f"gains.{n} = {v[f'gains.{n}']:g} 1/s exceeds 1/T = {1 / period:g} 1/s: "
                    f"eq. (51) needs a = k T <= 1")
    return ""


def ControllerNode(**node_options) -> PumpCommandNode:  # noqa: N802 -- built like a node class
    """The `backstepping_controller` node (graph/composed.py builds it by this name)."""
    return PumpCommandNode(BacksteppingRole(), **node_options)


def main(args=None) -> int:
    return run_node(ControllerNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
