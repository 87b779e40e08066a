"""ROS node `relay_identification`: the automatic relay identification over the stroke (seed 004
§7), in place of the position controller.

    ros2 run hyd_backstepping identification --ros-args -p use_sim_time:=true
    (then call /hyd/identification/start, std_srvs/Trigger)

It answers every measured sample with a pump voltage stamped like the sample (the controllers'
shell, pump_command_node.py around control/loop.py, so lockstep and the selector's watchdog work,
a re-sent sample is answered again the same way and a restart of the rig's clock aborts a running
sweep): 0 V while idle, then for each set position the RelaySweep of identification/sweep.py --
move there under P control, rest, relay, detect the sustained oscillation -- and finally 0 V
again. Run it instead of the backstepping / PID controller (all of
them publish /hyd/control/pump_voltage).

- Progress ("position i of N ...") on /hyd/identification/progress (std_msgs/String, latched) and
  in the log; the result (YAML text, the same as the file) on /hyd/identification/result (latched),
  written to `output_dir`/result.yaml with the plot result.png.
- Abort: /hyd/identification/abort, an all-stop on /hyd/safety/state, a stale or malformed
  sample, or the sweep's own checks (band, no convergence, positioning timeout) -- from the next
  sample on the node commands 0 V. Results of the positions finished so far are still written.
"""
from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticStatus
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics
from hyd_msgs_util.loop_params import LOOP_CONFIG, RATE_DEF, REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.sensor_params import ENCODER_STEP, SENSORS_CONFIG, sensor_param_defs
from hyd_msgs_util.service_reply import Reply
from hyd_msgs_util.text_topics import encode_result

from hyd_backstepping.control.loop import Answer, PumpCommandLoop
from hyd_backstepping.control.loop_sweep import SweepLaw
from hyd_backstepping.identification import result as result_file
from hyd_backstepping.identification.sweep import ABORTED, DONE, MOVE_PROFILES, IdentificationSettings, \
    PositionResult
from hyd_backstepping.identification.limit_cycle import DetectorSettings
from hyd_backstepping.nodes.pump_command_node import PumpCommandNode, PumpCommandRole

NODE_NAME = contract.IDENTIFICATION_NODE
START_SERVICE = contract.IDENTIFICATION_START_SERVICE
ABORT_SERVICE = contract.IDENTIFICATION_ABORT_SERVICE
PROGRESS_TOPIC = contract.IDENTIFICATION_PROGRESS.name
RESULT_TOPIC = contract.IDENTIFICATION_RESULT.name
SWEEP_RUNNING = "a sweep is running"  # a start while one runs: done already
LATCHED = contract.IDENTIFICATION_RESULT.qos

PARAM_DEFS = (
    ParamDef("positions", "set positions of the sweep", "m", kind=list, item=float),
    ParamDef("relay.amplitude", "relay amplitude M", "V", 0.1, 10.0),
    ParamDef("relay.hysteresis", "relay hysteresis eps", "m", 0.0, 1e-3),
    ParamDef("move.position_gain", "P gain that brings the piston to a set position", "V/m",
             100.0, 1e6),
    ParamDef("move.timeout_s", "time to reach rest at a set position", "s", 1.0, 600.0),
    ParamDef("move.profile", "p: P at full flow; smooth: trapezoidal path, speed fed forward",
             kind=str, choices=MOVE_PROFILES),
    ParamDef("move.speed", "the smooth path's cruise speed (below full flow)", "m/s", 1e-4, 0.05),
    ParamDef("move.acceleration", "the smooth path's acceleration", "m/s^2", 1e-3, 10.0),
    ParamDef("rest.band", "at rest: |x - x_set| within this ...", "m", 1e-6, 1e-3),
    ParamDef("rest.time_s", "... for this long", "s", 0.0, 10.0),
    ParamDef("band", "the relay test aborts beyond this from the set position", "m", 1e-4, 0.05),
    ParamDef("detector.settle_cycles", "relay cycles ignored at switch-on", "", 0, 100, kind=int),
    ParamDef("detector.stable_cycles", "consecutive cycles that must agree", "", 2, 100, kind=int),
    ParamDef("detector.period_tolerance", "relative spread of their periods", "", 1e-4, 0.5),
    ParamDef("detector.amplitude_tolerance", "relative spread of their amplitudes", "", 1e-4, 0.5),
    ParamDef("detector.max_cycles", "no sustained oscillation within this many cycles: abort", "",
             3, 10000, kind=int),
    ParamDef("detector.max_time_s", "... or within this relay time", "s", 0.1, 600.0),
    ParamDef("detector.harmonics", "harmonics of the fitted waveform", "", 1, 30, kind=int),
    # the encoder's resolution is the sensors' fact (config/sensors.yaml, shared `/**`)
    *sensor_param_defs((ENCODER_STEP,)),
    ParamDef("damping_position_unit", "eq. (7.3) takes R_crit in V per this length", "m",
             1e-9, 1.0),
    ParamDef("stale_after_s", "a sample older than this during a sweep aborts it", "s",
             1e-3, 10.0),
    ParamDef("output_dir", "result.yaml and result.png are written here", kind=str),
    RATE_DEF,
    *REALTIME_DEFS,
)


def settings_from(v: Mapping[str, Any]) -> IdentificationSettings:
    return IdentificationSettings(
        positions=tuple(float(p) for p in v["positions"]), amplitude=v["relay.amplitude"],
        hysteresis=v["relay.hysteresis"], position_gain=v["move.position_gain"],
        move_profile=v["move.profile"], move_speed=v["move.speed"],
        move_acceleration=v["move.acceleration"],
        rest_band=v["rest.band"], rest_time=v["rest.time_s"], move_timeout=v["move.timeout_s"],
        band=v["band"], damping_position_unit=v["damping_position_unit"],
        detector=DetectorSettings(
            settle_cycles=v["detector.settle_cycles"], stable_cycles=v["detector.stable_cycles"],
            period_tolerance=v["detector.period_tolerance"],
            amplitude_tolerance=v["detector.amplitude_tolerance"],
            max_cycles=v["detector.max_cycles"], max_time=v["detector.max_time_s"],
            harmonics=v["detector.harmonics"], encoder_step=v[ENCODER_STEP]))


def _validate(v: Mapping[str, Any]) -> str:
    try:
        positions = [float(p) for p in v["positions"]]
    except (TypeError, ValueError):
        return "positions must be a list of numbers [m]"
    if not positions or any(not (math.isfinite(p) and 0.0 <= p <= 0.5) for p in positions):
        return "positions must be a non-empty list within the stroke 0 .. 0.5 m"
    return settings_from(v).check()


class IdentificationRole(PumpCommandRole):
    """The relay sweep (control/loop_sweep.py) on the pump-command shell, with the start and abort
    services, the all-stop it listens to, its progress and its result."""

    node_name = NODE_NAME
    label = "relay identification"
    param_defs = PARAM_DEFS
    config_files = (SENSORS_CONFIG, LOOP_CONFIG, REALTIME_CONFIG, "identification.yaml")
    follows_reference = False
    answer_silence = False  # samples that stop leave the sweep waiting; a stale one aborts it

    def validate(self, v: Mapping[str, Any]) -> str:
        return _validate(v)

    def build(self, node: PumpCommandNode) -> SweepLaw:
        self.node, self.params, self.log = node, node.params, node.get_logger()
        self.law = SweepLaw(self._say, self._log_position)
        self.pub_progress = node.create_publisher(String, PROGRESS_TOPIC, LATCHED)
        self.pub_result = node.create_publisher(String, RESULT_TOPIC, LATCHED)
        node.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                                 contract.SAFETY_STATE.qos)
        node.create_service(Trigger, START_SERVICE, self._on_start)
        node.create_service(Trigger, ABORT_SERVICE, self._on_abort)
        self._progress = ""
        self.result_path: Optional[Path] = None
        self._reported = False
        self._plotter: Optional[threading.Thread] = None
        self._say("idle")
        return self.law

    def describe(self) -> str:
        return (f"relay identification up: {len(self.params['positions'])} positions, "
                f"M = {self.params['relay.amplitude']:g} V; call {START_SERVICE}")

    # ------------------------------------------------------------------ services, safety
    def _on_start(self, request, response):
        if self.law.running:   # idempotent: a repeated start is done already
            return Reply.already(SWEEP_RUNNING).fill(response)
        if self.law.stopped:
            response.success, response.message = False, "the selector is in all-stop: reset it first"
            return response
        sweep = self.law.start(settings_from(self.params.values))
        self.result_path = None
        self._reported = False
        n = len(sweep.s.positions)
        response.success, response.message = True, f"sweep over {n} positions starts at the next sample"
        self.log.info(response.message)
        return response

    def _on_abort(self, request, response):
        if not self.law.running:   # idempotent: nothing to abort is done already
            return Reply.already("no sweep is running").fill(response)
        self.law.interrupt("aborted on request")
        self._finish()
        response.success, response.message = True, self._progress
        return response

    def _on_safety(self, msg: DiagnosticStatus) -> None:
        v = diagnostics.values_of(msg)
        running = self.law.running
        self.law.all_stop(v.get("stopped") == "True", v.get("cause", ""))
        if running and not self.law.running:
            self._finish()

    # ------------------------------------------------------------------ the loop's hooks
    def answered(self, answer: Answer) -> None:
        if answer.fault:
            self.law.interrupt(answer.fault)  # a sample answered in the sweep's stead
        if self.law.sweep is not None and self.law.sweep.finished:
            self._finish()  # after the answer: writing the files and the plot takes a while

    def bad_sample(self, reason: str) -> None:
        if self.law.running:
            self.law.interrupt(f"malformed sample: {reason}")
            self._finish()

    def _log_position(self, index: int, r: PositionResult) -> None:
        self.log.info(
            f"position {index + 1}: {r.position * 1e3:.1f} mm: T_crit "
            f"{r.t_crit * 1e3:.2f} ms, A_osc {r.a_osc * 1e6:.1f} um, R_crit "
            f"{r.r_crit:.4g} V/m, xi {r.xi:.3f}, omega_crit {r.omega_crit:.1f} rad/s, "
            f"{r.cycles_needed} cycles, {r.position_time:.1f} s")

    def _say(self, text: str) -> None:
        if text != self._progress:
            self._progress = text
            self.pub_progress.publish(String(data=text))
            self.log.info(f"identification: {text}")

    def _finish(self) -> None:
        """Publish and write the result of a finished sweep, once."""
        if self._reported:
            return
        self._reported = True
        sw = self.law.sweep
        self._say(sw.progress())
        data = result_file.to_dict(sw.s, sw.results, sw.fits(), sw.rig_time, sw.state, sw.reason)
        out = Path(self.params["output_dir"])
        try:
            # the file first: whoever gets the result message may open it at once
            result_file.write(out / "result.yaml", data)
            self.result_path = out / "result.yaml"
        except OSError as exc:
            self.log.error(f"result not written to {out}: {exc}")
        self.pub_result.publish(String(data=encode_result(data)))
        if sw.results and self.result_path is not None:
            # The plot takes seconds (matplotlib): drawn beside the loop, which goes on answering
            # samples -- drawn here, the node answered none for 2-5 s on a loaded machine and the
            # selector's wall watchdog tripped. Not a daemon: a node told to stop finishes it.
            self._plotter = threading.Thread(target=self._plot, args=(data, out / "result.png"),
                                             name="result-plot")
            self._plotter.start()
        if self.result_path is None:
            return
        text = f"identification {sw.state}: {len(sw.results)} positions, result in {out}/result.yaml"
        # one severity per call site: rclpy refuses a call site whose severity changes
        if sw.state == DONE:
            self.log.info(text)
        else:
            self.log.warning(text)

    def _plot(self, data: dict, path: Path) -> None:
        try:
            tmp = path.with_name(path.stem + ".tmp" + path.suffix)
            result_file.plot(data, tmp)
            tmp.replace(path)   # a reader never sees half a plot
            self.log.info(f"result plot: {path}")
        except Exception as exc:  # noqa: BLE001 -- a plot that fails must not end the node
            self.log.error(f"result plot not drawn to {path}: {exc}")

    def report(self, loop: PumpCommandLoop) -> tuple[int, str, dict[str, Any]]:
        sw = self.law.sweep
        state = "idle" if sw is None else sw.state
        level = diagnostics.WARN if state == ABORTED else diagnostics.OK
        values = {"state": state, "progress": self._progress, "samples": loop.samples,
                  "bad_samples": loop.bad_inputs,
                  "positions_done": 0 if sw is None else len(sw.results),
                  "rig_time_s": 0.0 if sw is None else sw.rig_time,
                  "result_file": str(self.result_path or "")}
        return level, self._progress, values


def IdentificationNode(**node_options) -> PumpCommandNode:  # noqa: N802 -- built like a node class
    """The `relay_identification` node."""
    return PumpCommandNode(IdentificationRole(), **node_options)


def main(args=None) -> int:
    return run_node(IdentificationNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
