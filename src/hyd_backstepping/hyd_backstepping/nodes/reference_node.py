"""ROS node `reference`: the reference trajectory x_d, v_d, a_d, in chunks sent ahead.

    ros2 run hyd_backstepping reference --ros-args -p trajectory:=poly-10mm-2s -p autostart:=true

Timed by the measured samples (see reference_generator), which it reads in their batches
(/hyd/sample/batch, 50 Hz) -- not at the sample rate: for each batch it publishes one chunk
(`trajectory_msgs/JointTrajectory`, as ros2_control's joint trajectory controller takes them)
with the points up to `lead_periods` (0.2 s) after the newest sample, analytic, not
differentiated, each chunk continuing where the last one ended. So a chunk that comes late never
leaves the controller without points: it holds 0.2 s of them. Trajectories come from
`trajectory_file` (default config/trajectories.yaml); `trajectory` selects one -- a set that names an
unknown trajectory, or one that leaves the stroke or exceeds the rig's speed (K_Q alpha_max / A1 at
full pump flow, from the model parameters) or `limits.max_acceleration`, is refused with the reason.
Services: /hyd/reference/start, /hyd/reference/stop (std_srvs/Trigger); both take effect at the
first point not sent yet, `lead_periods` after the request. Status: /hyd/reference/status.
"""
from __future__ import annotations

from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_path
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.loop_params import NICE_DEF
from hyd_msgs_util.realtime import renice
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.units import NS_PER_S
from hyd_plant_sim.model_params import model_param_defs
from hyd_plant_sim.rig_params import from_mapping

from hyd_backstepping.reference.generator import RUNNING, ReferenceGenerator
from hyd_backstepping.reference.trajectories import Limits, TrajectoryError, load_trajectory_file

NODE_NAME = contract.REFERENCE_NODE
CONFIG_FILES = ("rig_model.yaml", "reference.yaml")

PARAM_DEFS = (
    ParamDef("trajectory_file", "YAML file of trajectories ('' = config/trajectories.yaml)",
             read_only=True, kind=str),
    ParamDef("trajectory", "selected trajectory (a name in the trajectory file)", kind=str),
    ParamDef("autostart", "start the selected trajectory at the first sample", read_only=True,
             kind=bool),
    ParamDef("rate_hz", "control rate", "Hz", 10.0, 10000.0, read_only=True),
    ParamDef("lead_periods", "the reference is sent this many periods ahead of its stamp", "",
             1, 1000, read_only=True, kind=int),
    ParamDef("limits.max_acceleration", "largest reference acceleration accepted", "m/s^2", 1e-4, 10.0),
    ParamDef("limits.speed_fraction", "accepted speed as a fraction of K_Q alpha_max / A1", "",
             0.1, 1.0),
    ParamDef("limits.stroke_margin", "keep the reference this far from both end stops", "m", 0.0, 0.1),
    NICE_DEF,
    ParamDef("start_tolerance", "a start is refused unless the piston is this close to the start",
             "m", 1e-6, 0.05),
)


class ReferenceNode(Node):
    def __init__(self, **node_options) -> None:
        # node_options (e.g. cli_args, parameter_overrides) let the composed runner configure
        # this node apart from others in the same process
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, (*model_param_defs(), *PARAM_DEFS), CONFIG_FILES,
                                      validate=self._validate, on_change=self._on_change)
        v = self.params.values
        path = v["trajectory_file"] or str(config_path("trajectories.yaml"))
        try:
            trajectories = load_trajectory_file(path)
        except TrajectoryError as exc:
            raise StartupError(str(exc)) from None
        self.gen = ReferenceGenerator(trajectories, self._limits(v), int(round(NS_PER_S / v["rate_hz"])),
                                      v["start_tolerance"], v["lead_periods"])
        problem = self.gen.select(v["trajectory"])
        if problem:
            raise StartupError(f"parameter trajectory: {problem}")
        self._autostart = v["autostart"]
        self.pub_ref = self.create_publisher(JointTrajectory, contract.REFERENCE.name,
                                             contract.REFERENCE.qos)
        self.pub_status = self.create_publisher(String, contract.REFERENCE_STATUS.name,
                                                contract.REFERENCE_STATUS.qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_subscription(JointTrajectory, contract.SAMPLE_BATCH.name, self._on_samples,
                                 contract.SAMPLE_BATCH.qos, raw=True)
        self.create_service(Trigger, contract.REFERENCE_START_SERVICE, self._on_start)
        self.create_service(Trigger, contract.REFERENCE_STOP_SERVICE, self._on_stop)
        self.create_timer(1.0, self._publish_diagnostics)
        self._bad_samples = 0
        self._last_status = ""
        self._publish_status()
        # The controller waits for these points: a browser drawing on the same two cores (the
        # control desk's page) starved this node past the 0.2 s lead once -- 0 V faults, then a
        # watchdog trip. Ahead of such work, behind the loop's SCHED_FIFO processes.
        refused = renice(v["nice"])
        if refused:
            self.get_logger().warning(f"{refused}: the reference runs at the normal priority")
        self.get_logger().info(f"reference up: {len(trajectories)} trajectories from {path}; "
                               f"selected {v['trajectory']}")

    # ------------------------------------------------------------------ parameters
    def _limits(self, v: Mapping[str, Any]) -> Limits:
        prm = from_mapping(v)
        m = v["limits.stroke_margin"]
        return Limits(x_min=m, x_max=prm.stroke - m,
                      max_speed=v["limits.speed_fraction"] * prm.max_speed,
                      max_acceleration=v["limits.max_acceleration"])

    def _validate(self, v: Mapping[str, Any]) -> str:
        gen = getattr(self, "gen", None)
        if gen is None:
            return ""
        if (gen.state == RUNNING and gen.selected is not None
                and v["trajectory"] != gen.selected.name):
            # refused, not accepted-and-ignored: the parameter must say what will run next
            return (f"trajectory: {gen.selected.name} is running; call "
                    f"{contract.REFERENCE_STOP_SERVICE} first")
        saved = gen.limits
        gen.limits = self._limits(v)
        try:
            return gen.check(v["trajectory"])
        finally:
            gen.limits = saved

    def _on_change(self, changed: dict[str, Any]) -> None:
        v = self.params.values
        self.gen.limits = self._limits(v)
        self.gen.start_tolerance = v["start_tolerance"]
        if "trajectory" in changed:
            problem = self.gen.select(v["trajectory"])
            if problem:  # e.g. one is running: the parameter changed, the selection did not
                self.get_logger().warning(f"trajectory {v['trajectory']} not selected: {problem}")
            self._publish_status()

    # ------------------------------------------------------------------ samples, services
    def _on_samples(self, data: bytes) -> None:
        try:
            samples = messages.samples_from_batch(data)
        except messages.MessageError as exc:
            self._bad_samples += 1
            self.get_logger().warning(f"ignoring sample batch: {exc}", throttle_duration_sec=1.0)
            return
        chunk: list = []
        for s in samples:
            if self._autostart and self.gen.last_x is None:
                self.gen.last_x = s.x
                reply = self.gen.request_start()
                if not reply.done:
                    self.get_logger().error(f"autostart refused: {reply.message}")
            restarts = self.gen.restarts
            points = self.gen.on_sample(s.stamp_ns, s.x, s.values())
            if self.gen.restarts != restarts and chunk:
                # the rig restarted within the batch: what went before is the old clock's
                self.pub_ref.publish(messages.reference_chunk_bytes(chunk))
                chunk = []
            chunk += points
        if chunk:
            self.pub_ref.publish(messages.reference_chunk_bytes(chunk))
        self._publish_status()

    def _on_start(self, request, response):
        reply = self.gen.request_start()
        # one severity per call site: rclpy refuses a call site whose severity changes
        if reply.done:
            self.get_logger().info(reply.message)
        else:
            self.get_logger().warning(reply.message)
        return reply.fill(response)

    def _on_stop(self, request, response):
        reply = self.gen.request_stop()
        self._publish_status()
        return reply.fill(response)

    def _publish_status(self) -> None:
        text = self.gen.status().text()
        if text != self._last_status:
            self._last_status = text
            self.pub_status.publish(String(data=text))
            self.get_logger().info(f"trajectory status {text}")

    def _publish_diagnostics(self) -> None:
        st = self.gen.status()
        values = {"trajectory": st.trajectory, "state": st.state, "start_stamp_ns": st.start_ns,
                  "hold_m": self.gen.hold if self.gen.hold is not None else "none",
                  "bad_samples": self._bad_samples}
        level = diagnostics.OK if self.gen.last_x is not None else diagnostics.WARN
        message = f"{st.trajectory} {st.state}" if self.gen.last_x is not None else "no samples yet"
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: reference trajectory", level, message, values)))


def main(args=None) -> int:
    return run_node(ReferenceNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
