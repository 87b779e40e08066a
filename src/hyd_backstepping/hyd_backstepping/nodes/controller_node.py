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

Adaptation (control/adaptation.py): `adaptation.enabled` and the rates `adaptation.rate_*` are
live; the bounds are read-only. The estimates are on /diagnostics (`est_dv`, `est_fc`, `est_f0`,
`est_kq`, and `adapt_frozen`: why they do not move now). They learn only while the selector's
state (/hyd/safety/state) says the pump follows this controller: mode 1, no all-stop, no manual
override (no state heard: frozen). They survive a restart of the observers; the service
~/save_estimates (std_srvs/Trigger) writes them to `adaptation.estimates_file` as a parameter
file this node loads (--ros-args --params-file FILE: control/model_file.py).
"""
from __future__ import annotations

from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticStatus
from std_srvs.srv import Trigger

from hyd_msgs_util import contract
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import LOOP_CONFIG, REALTIME_CONFIG
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.selector_state import UNHEARD, controller_drives_pump, state_from_status
from hyd_msgs_util.sensor_params import ENCODER_STEP, SENSORS_CONFIG, sensor_param_defs
from hyd_msgs_util.service_reply import Reply
from hyd_msgs_util.units import S_PER_NS
from hyd_plant_sim.model_params import model_param_defs
from hyd_plant_sim.rig_params import from_mapping

from hyd_backstepping.control.adaptation import (SIGN_SOURCES, AdaptationSettings, model_estimates,
                                                  settings_from_mapping)
from hyd_backstepping.control.backstepping import (GAIN_NAMES, BacksteppingController,
                                                   ObserverSettings, gains_from_mapping)
from hyd_backstepping.control.model_file import (LUMPED_FORCE, ModelFileError, estimates_model,
                                                 model_file_text, write_model_file)
from hyd_backstepping.control.estimators import VELOCITY_SOURCES
from hyd_backstepping.control.loop import PumpCommandLoop
from hyd_backstepping.nodes.pump_command_node import (TRACKING_DEFS, PumpCommandNode, PumpCommandRole,
                                                       tracking_report)

NODE_NAME = contract.BACKSTEPPING_NODE
CONFIG_FILES = ("rig_model.yaml", SENSORS_CONFIG, LOOP_CONFIG, REALTIME_CONFIG, "controller.yaml")
CONTROL_MODE = 1
"""The valve mode the law is written for (pump -> chamber A, chamber B -> tank)."""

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
    ParamDef("friction.sign_source", "velocity whose smooth sign the friction follows",
             read_only=True, kind=str, choices=SIGN_SOURCES),
)

ADAPTATION_DEFS = (
    ParamDef("adaptation.enabled", "learn Dv, fc, the lumped force and K_Q online", kind=bool),
    ParamDef("adaptation.rate_dv", "update rate of Dv (times v^2: its inverse time constant)",
             "s/m^2", 0.0, 1e7),
    ParamDef("adaptation.rate_fc", "update rate of the sign-following Coulomb friction", "1/s",
             0.0, 100.0),
    ParamDef("adaptation.rate_f0", "update rate of the lumped constant force", "1/s", 0.0, 100.0),
    ParamDef("adaptation.rate_kq", "update rate of the K_Q factor", "1/s", 0.0, 100.0),
    ParamDef("adaptation.dv_min", "projection bound: least Dv", "N*s/m", 0.0, 1e8, read_only=True),
    ParamDef("adaptation.dv_max", "projection bound: largest Dv", "N*s/m", 0.0, 1e8, read_only=True),
    ParamDef("adaptation.fc_min", "projection bound: least Coulomb friction", "N", 0.0, 1e5,
             read_only=True),
    ParamDef("adaptation.fc_max", "projection bound: largest Coulomb friction", "N", 0.0, 1e5,
             read_only=True),
    ParamDef("adaptation.f0_min", "projection bound: least lumped force", "N", -1e6, 1e6,
             read_only=True),
    ParamDef("adaptation.f0_max", "projection bound: largest lumped force", "N", -1e6, 1e6,
             read_only=True),
    ParamDef("adaptation.kq_min", "projection bound: least K_Q factor", "", 0.1, 10.0, read_only=True),
    ParamDef("adaptation.kq_max", "projection bound: largest K_Q factor", "", 0.1, 10.0,
             read_only=True),
    ParamDef("adaptation.rest_band_steps", "frozen while the reference rests and |e| is within "
             "this many encoder steps", "", 0.0, 100.0, read_only=True),
    ParamDef("adaptation.dead_zone", "a low-passed force residual within this does not move the "
             "estimates (robust to sensor noise)", "N", 0.0, 1e5),
    ParamDef(LUMPED_FORCE, "lumped force the adaptation starts from, beyond the model's", "N",
             -1e6, 1e6, read_only=True),
    ParamDef("adaptation.estimates_file", "where ~/save_estimates writes the estimates (a "
             "parameter file of this node; relative to the working directory)", kind=str),
)


def adaptation_settings(v: Mapping[str, Any]) -> AdaptationSettings:
    """The adaptation's settings from the node's parameters."""
    return settings_from_mapping(v, v[ENCODER_STEP])


class BacksteppingRole(PumpCommandRole):
    """The backstepping law on the pump-command shell (pump_command_node.py)."""

    node_name = NODE_NAME
    label = "position control"
    param_defs = (*model_param_defs(), *sensor_param_defs((ENCODER_STEP,)), *PARAM_DEFS,
                  *ADAPTATION_DEFS)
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
                                           node.period_ns * S_PER_NS, obs,
                                           adaptation=adaptation_settings(v),
                                           friction_sign=v["friction.sign_source"],
                                           lumped_force=v[LUMPED_FORCE])
        self.ctrl.adapt.hold = controller_drives_pump(UNHEARD, CONTROL_MODE)  # fail closed
        self.log = node.get_logger()
        node.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                                 contract.SAFETY_STATE.qos)
        node.create_service(Trigger, f"~/{SAVE_ESTIMATES}", self._save_estimates)
        return self.ctrl

    def on_change(self, changed: dict[str, Any]) -> None:
        if any(k.startswith("gains.") for k in changed):
            self.ctrl.set_gains(gains_from_mapping(self.params.values), self.params["gain_ramp_s"])
        if any(k.startswith("adaptation.") for k in changed):
            self.ctrl.adapt.configure(adaptation_settings(self.params.values))

    def _on_safety(self, msg: DiagnosticStatus) -> None:
        hold = controller_drives_pump(state_from_status(msg), CONTROL_MODE)
        if hold != self.ctrl.adapt.hold and self.params["adaptation.enabled"]:
            self.log.info(f"adaptation {'frozen: ' + hold if hold else 'learning'}")
        self.ctrl.adapt.hold = hold

    def _save_estimates(self, _request, response):
        est = self.ctrl.adapt.estimates
        model, extra = estimates_model(est, self.ctrl.prm.KQ)
        try:
            text = model_file_text(model, f"{NODE_NAME}: adapted estimates ({self.ctrl.adapt.updates} "
                                          f"updates)", extra)
            path = write_model_file(self.params["adaptation.estimates_file"], text)
        except (ModelFileError, OSError) as exc:
            return Reply.refused(f"estimates not saved: {exc}").fill(response)
        return Reply.ok(f"estimates saved to {path}: Dv = {est.dv:.5g} N s/m, fc = {est.fc:.5g} N, "
                        f"f0 = {est.f0:.5g} N, K_Q x {est.kq:.4f}").fill(response)
    def describe(self) -> str:
        v = self.params.values
        return (f"backstepping controller up: {v['rate_hz']:g} Hz, velocity from "
                f"{v['observer.velocity_source']}, k1={v['gains.k1']:g} k2={v['gains.k2']:g} "
                f"k3={v['gains.k3']:g}")

    def report(self, loop: PumpCommandLoop) -> tuple[int, str, dict[str, Any]]:
        g, a = self.ctrl.gains, self.ctrl.adapt
        est = a.estimates
        return tracking_report(loop, {
            **{f"gain_{n}": getattr(g, n) for n in ("k1", "k2", "k3", "k4", "k5")},
            "adapt_enabled": a.settings.enabled,
            "adapt_frozen": (a.hold or a.frozen) if a.settings.enabled else a.frozen,
            "adapt_updates": a.updates, "est_dv": est.dv, "est_fc": est.fc, "est_f0": est.f0,
            "est_kq": est.kq})


SAVE_ESTIMATES = "save_estimates"
SEPARATION = 0.5
"""The identifier's fastest rate may be at most this fraction of the motion observer's bandwidth
(adaptation.py: time-scale separation)."""


def _validate(v: Mapping[str, Any]) -> str:
    a = adaptation_settings(v)
    problem = a.check()
    if problem:
        return problem
    prm = from_mapping(v)
    start = model_estimates(prm, v[LUMPED_FORCE])
    if a.clip(start) != start:
        return (f"the model's terms (Dv {start.dv:g} N s/m, fc {start.fc:g} N, lumped force "
                f"{start.f0:g} N, K_Q factor 1) lie outside the adaptation's bounds")
    fastest = max(a.rate_dv * prm.max_speed ** 2, a.rate_fc, a.rate_f0, a.rate_kq)
    limit = SEPARATION * v["observer.bandwidth"]
    if fastest > limit:
        return (f"adaptation rates up to {fastest:.3g} 1/s (rate_dv times the full speed squared, "
                f"rate_fc, rate_f0, rate_kq) exceed {SEPARATION:g} x observer.bandwidth = "
                f"{limit:g} 1/s: the identifier must be slower than the observer it learns from")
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
