"""ROS node `relay_identification`: the automatic relay identification over the stroke (seed 004
§7), in place of the position controller.

    ros2 run hyd_backstepping identification --ros-args -p use_sim_time:=true
    (then call /hyd/identification/start, std_srvs/Trigger)

It answers every measured sample with a pump voltage stamped like the sample (as the controllers
do, so lockstep and the selector's watchdog work): 0 V while idle, then for each set position the
RelaySweep of identification.py -- move there under P control, rest, relay, detect the sustained
oscillation -- and finally 0 V again. Run it instead of the backstepping / PID controller (all of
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
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.loop_params import LOOP_CONFIG, RATE_DEF, REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.series_publisher import SeriesPublisher

from . import identification_result as result_file
from .identification import ABORTED, DONE, IdentificationSettings, RelaySweep
from .limit_cycle import DetectorSettings

NODE_NAME = "relay_identification"
START_SERVICE = contract.IDENTIFICATION_START_SERVICE
ABORT_SERVICE = contract.IDENTIFICATION_ABORT_SERVICE
PROGRESS_TOPIC = contract.IDENTIFICATION_PROGRESS.name
RESULT_TOPIC = contract.IDENTIFICATION_RESULT.name
SWEEP_RUNNING = "a sweep is running"  # the start refused (a session acts on it: experiment.py)
LATCHED = contract.IDENTIFICATION_RESULT.qos

PARAM_DEFS = (
    ParamDef("positions", "set positions of the sweep", "m", kind=list, item=float),
    ParamDef("relay.amplitude", "relay amplitude M", "V", 0.1, 10.0),
    ParamDef("relay.hysteresis", "relay hysteresis eps", "m", 0.0, 1e-3),
    ParamDef("move.position_gain", "P gain that brings the piston to a set position", "V/m",
             100.0, 1e6),
    ParamDef("move.timeout_s", "time to reach rest at a set position", "s", 1.0, 600.0),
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
    # the encoder's resolution is the I/O map's fact (config/io_bridge.yaml, shared `/**`)
    ParamDef("io.encoder_m_per_count", "resolution of the position reading", "m", 1e-9, 1e-3,
             read_only=True),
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
        rest_band=v["rest.band"], rest_time=v["rest.time_s"], move_timeout=v["move.timeout_s"],
        band=v["band"], damping_position_unit=v["damping_position_unit"],
        detector=DetectorSettings(
            settle_cycles=v["detector.settle_cycles"], stable_cycles=v["detector.stable_cycles"],
            period_tolerance=v["detector.period_tolerance"],
            amplitude_tolerance=v["detector.amplitude_tolerance"],
            max_cycles=v["detector.max_cycles"], max_time=v["detector.max_time_s"],
            harmonics=v["detector.harmonics"], encoder_step=v["io.encoder_m_per_count"]))


def _validate(v: Mapping[str, Any]) -> str:
    try:
        positions = [float(p) for p in v["positions"]]
    except (TypeError, ValueError):
        return "positions must be a list of numbers [m]"
    if not positions or any(not (math.isfinite(p) and 0.0 <= p <= 0.5) for p in positions):
        return "positions must be a non-empty list within the stroke 0 .. 0.5 m"
    return settings_from(v).check()


class IdentificationNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, PARAM_DEFS, ("io_bridge.yaml", LOOP_CONFIG,
                                                         REALTIME_CONFIG, "identification.yaml"),
                                      validate=_validate)
        self.pub_u = self.create_publisher(JointState, contract.CONTROL_COMMAND.name,
                                           contract.CONTROL_COMMAND.qos)
        self.u_batch = SeriesPublisher(self, contract.CONTROL_COMMAND_BATCH, [contract.PUMP_CHANNEL],
                                       int(round(1e9 / self.params["rate_hz"])))
        self.pub_progress = self.create_publisher(String, PROGRESS_TOPIC, LATCHED)
        self.pub_result = self.create_publisher(String, RESULT_TOPIC, LATCHED)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_subscription(JointState, contract.SAMPLE.name, self._on_sample,
                                 contract.NEWEST_SAMPLE_QOS, raw=True)
        self.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                                 contract.SAFETY_STATE.qos)
        self.create_service(Trigger, START_SERVICE, self._on_start)
        self.create_service(Trigger, ABORT_SERVICE, self._on_abort)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(0.05, self.u_batch.poll, clock=steady)
        self.sweep: Optional[RelaySweep] = None
        self._stopped = False           # the selector's all-stop is latched
        self._last: Optional[tuple[int, float]] = None   # (stamp, u) last answered
        self._progress = ""
        self._samples = 0
        self._bad = 0
        self.result_path: Optional[Path] = None
        self._reported = False
        self._say("idle")
        self.get_logger().info(f"relay identification up: {len(self.params['positions'])} "
                               f"positions, M = {self.params['relay.amplitude']:g} V; call "
                               f"{START_SERVICE}")

    # ------------------------------------------------------------------ services, safety
    def _on_start(self, request, response):
        if self.sweep is not None and not self.sweep.finished:
            response.success, response.message = False, SWEEP_RUNNING
            return response
        if self._stopped:
            response.success, response.message = False, "the selector is in all-stop: reset it first"
            return response
        self.sweep = RelaySweep(settings_from(self.params.values))
        self.result_path = None
        self._reported = False
        n = len(self.sweep.s.positions)
        response.success, response.message = True, f"sweep over {n} positions starts at the next sample"
        self.get_logger().info(response.message)
        return response

    def _on_abort(self, request, response):
        if self.sweep is None or self.sweep.finished:
            response.success, response.message = False, "no sweep is running"
            return response
        self._abort("aborted on request")
        self._finish()
        response.success, response.message = True, self._progress
        return response

    def _on_safety(self, msg: DiagnosticStatus) -> None:
        v = diagnostics.values_of(msg)
        self._stopped = v.get("stopped") == "True"
        if self._stopped and self.sweep is not None and not self.sweep.finished:
            self._abort(f"all-stop: {v.get('cause', '')}")
            self._finish()

    def _abort(self, why: str) -> None:
        """Abort now (0 V from here on); the result is written by `_finish`."""
        self.sweep.abort(why)

    # ------------------------------------------------------------------ the loop
    def _on_sample(self, data: bytes) -> None:
        try:
            s = messages.sample_from_bytes(data)
        except messages.MessageError as exc:
            self._bad += 1
            self.get_logger().warning(f"ignoring sample: {exc}", throttle_duration_sec=1.0)
            if self.sweep is not None and not self.sweep.finished:
                self._abort(f"malformed sample: {exc}")
                self._finish()
            return
        self._samples += 1
        if self._last is not None and s.stamp_ns == self._last[0]:
            self.pub_u.publish(messages.pump_voltage_bytes(self._last[1], s.stamp_ns))  # re-sent
            return
        u = 0.0
        sweep = self.sweep
        if sweep is not None and not sweep.finished:
            age = self.get_clock().now().nanoseconds - s.stamp_ns
            if self._stopped:
                self._abort("all-stop")
            elif age > self.params["stale_after_s"] * 1e9:
                self._abort(f"stale sample ({age * 1e-6:.1f} ms old)")
            else:
                index, state = sweep.index, sweep.state
                u = sweep.update(s.stamp_ns * 1e-9, s.x)
                if sweep.index != index:
                    r = sweep.results[-1]
                    self.get_logger().info(
                        f"position {index + 1}: {r.position * 1e3:.1f} mm: T_crit "
                        f"{r.t_crit * 1e3:.2f} ms, A_osc {r.a_osc * 1e6:.1f} um, R_crit "
                        f"{r.r_crit:.4g} V/m, xi {r.xi:.3f}, omega_crit {r.omega_crit:.1f} rad/s, "
                        f"{r.cycles_needed} cycles, {r.position_time:.1f} s")
                if (sweep.index, sweep.state) != (index, state):
                    self._say(sweep.progress())
                if sweep.finished:
                    u = 0.0
        self._last = (s.stamp_ns, u)
        self.pub_u.publish(messages.pump_voltage_bytes(u, s.stamp_ns))
        self.u_batch.add(s.stamp_ns, (u,))
        if sweep is not None and sweep.finished:
            self._finish()  # after the answer: writing the files and the plot takes a while

    def _say(self, text: str) -> None:
        if text != self._progress:
            self._progress = text
            self.pub_progress.publish(String(data=text))
            self.get_logger().info(f"identification: {text}")

    def _finish(self) -> None:
        """Publish and write the result of a finished sweep, once."""
        if self._reported:
            return
        self._reported = True
        sw = self.sweep
        self._say(sw.progress())
        data = result_file.to_dict(sw.s, sw.results, sw.fits(), sw.rig_time, sw.state, sw.reason)
        out = Path(self.params["output_dir"])
        try:
            # the files first: whoever gets the result message may open them at once
            result_file.write(out / "result.yaml", data)
            self.result_path = out / "result.yaml"
            if sw.results:
                result_file.plot(data, out / "result.png")
        except OSError as exc:
            self.get_logger().error(f"result not written to {out}: {exc}")
        self.pub_result.publish(String(data=yaml.safe_dump(data, sort_keys=False)))
        if self.result_path is None:
            return
        text = f"identification {sw.state}: {len(sw.results)} positions, result in {out}/result.yaml"
        # one severity per call site: rclpy refuses a call site whose severity changes
        if sw.state == DONE:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _publish_diagnostics(self) -> None:
        sw = self.sweep
        state = "idle" if sw is None else sw.state
        level = diagnostics.WARN if state == ABORTED else diagnostics.OK
        values = {"state": state, "progress": self._progress, "samples": self._samples,
                  "bad_samples": self._bad,
                  "positions_done": 0 if sw is None else len(sw.results),
                  "rig_time_s": 0.0 if sw is None else sw.rig_time,
                  "result_file": str(self.result_path or "")}
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: relay identification", level, self._progress, values)))


def main(args=None) -> int:
    return run_node(IdentificationNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
