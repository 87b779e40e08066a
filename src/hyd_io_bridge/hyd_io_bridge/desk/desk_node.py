"""ROS node `control_desk`: the operator's web desk for the rig, as ControlDesk is in the lab.

    ros2 run hyd_io_bridge control_desk            # then open http://127.0.0.1:8090/

Serves a page (web_server.py) that it keeps live over a websocket: plots of x and x_d, the error
with the +-0.1 mm band, u, the pressures and alpha from the 50 Hz batches (never the 1 kHz loop
topics: the desk adds no message to the loop's period); the selector's state; the trajectories
and the identification; the running controller's parameters. Everything it does is a request to
the node that owns the thing -- the selector for modes, all-stop, reset, manual override and the
manual command (which the selector's rules and dead-man judge), the reference node, the
identification node, a controller's parameter services -- so the desk adds no path to the
actuators. Its own dead-man (dead_man.py) makes the manual command 0 V within
`desk.hold_timeout_s` of a page that stops holding the jog (closed, frozen, killed).

Security: binds `desk.host` (127.0.0.1 by default); any other address only with `desk.token`
(access.py), which every page must present. All desk.* parameters are read-only at run time.

Long because it is the one place where a page's request becomes a ROS request (selector, reference,
identification, manual command and its dead-man): the plots' feed (plot_feed.py), the tuning panel
(tuning_client.py), the server (web_server.py) and every decision without ROS are apart already.
"""
from __future__ import annotations

import queue
import time
from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
import yaml

from hyd_msgs_util import contract, messages
from hyd_msgs_util.config_files import ConfigError, config_path, load_yaml
from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.loop_params import NICE_DEF
from hyd_msgs_util.realtime import freeze_heap, renice, set_fifo
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParamDef, ParameterBinder
from hyd_msgs_util.tracking_requirement import TRACKING_REQUIREMENT_M
from hyd_msgs_util.valve_modes import default_mode_table

from . import access
from .dead_man import JOG_REPEAT_S, DeadMan
from .plot_feed import PlotFeed
from .plot_window import window_csv
from .requests import Request
from .tuning_client import TuningClient
from .web_server import DeskServer, missing_assets

NODE_NAME = "control_desk"
REQUEST_POLL_S = 0.01
CONFIG_FILES = ("control_desk.yaml",)
TUNABLE_NODES = (contract.BACKSTEPPING_NODE, contract.PID_NODE)
"""The controllers whose parameters the desk's tuning panel shows (the one that is up)."""

PARAM_DEFS = (
    ParamDef("desk.host", "address the desk's web server binds (127.0.0.1: this machine only)",
             read_only=True, kind=str),
    ParamDef("desk.port", "TCP port of the desk's web server (0: any free port)", "", 0, 65535,
             read_only=True, kind=int),
    ParamDef("desk.token", "secret a page must present; required on any non-loopback address",
             read_only=True, kind=str),
    ParamDef("desk.frame_rate_hz", "plot frames sent to each page per second", "Hz", 5.0, 60.0,
             read_only=True),
    ParamDef("desk.hold_timeout_s", "a jog not repeated by its page for this long falls to 0 V",
             "s", 0.06, 0.15, read_only=True),
    NICE_DEF,
    ParamDef("desk.priority", "SCHED_FIFO priority of every thread of the desk, below the loop's "
             "(0: none, `nice` only)", "", 0, 49, read_only=True, kind=int),
    ParamDef("desk.manual_period_s", "the manual command is sent this often while manual is on",
             "s", 0.02, 0.1, read_only=True),
)


def _reply_text(resp: Any) -> tuple[bool, str]:
    return bool(resp.success), str(resp.message)


class ControlDeskNode(Node):
    """The node of the module docstring."""

    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, PARAM_DEFS, CONFIG_FILES)
        v = self.params.values
        problem = access.bind_problem(v["desk.host"], v["desk.token"]) or missing_assets()
        if problem:
            raise StartupError(problem)
        self.log = self.get_logger()
        self.feed = PlotFeed(self)
        self.dead_man = DeadMan(hold_timeout_s=v["desk.hold_timeout_s"])
        self.table = default_mode_table()
        self.safety: dict[str, Any] = {"heard": False}
        self.safety_heard_at: Optional[float] = None    # monotonic [s]; the selector sends 1 Hz
        self.reference_status = ""
        self.ident_progress = ""
        self.ident_result = ""
        self.manual_on = False          # as the selector's state says
        self.manual_sent: Optional[float] = None
        self.pressure_limit: Optional[float] = None
        self.trajectories = self._trajectory_names()
        self._requests: "queue.SimpleQueue[tuple[str, Request, float]]" = queue.SimpleQueue()
        self._closed_pages: "queue.SimpleQueue[str]" = queue.SimpleQueue()

        self._subscribe_states()
        self._create_clients()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # pages' requests are taken up every REQUEST_POLL_S (the EventsExecutor has no guard
        # conditions to wake it from another thread): at most that much added to a click's
        # all-stop, for ~1 % of a core
        self.create_timer(REQUEST_POLL_S, self._drain_requests, clock=steady)
        self.create_timer(min(0.02, v["desk.hold_timeout_s"] / 4), self._dead_man_tick, clock=steady)
        self._manual_period = v["desk.manual_period_s"]
        self.create_timer(1.0, self._slow_tick, clock=steady)
        self._serve(v)

    def _subscribe_states(self) -> None:
        self.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, self._on_safety,
                                 contract.SAFETY_STATE.qos)
        self.create_subscription(String, contract.REFERENCE_STATUS.name, self._on_ref_status,
                                 contract.REFERENCE_STATUS.qos)
        self.create_subscription(String, contract.IDENTIFICATION_PROGRESS.name, self._on_progress,
                                 contract.IDENTIFICATION_PROGRESS.qos)
        self.create_subscription(String, contract.IDENTIFICATION_RESULT.name, self._on_result,
                                 contract.IDENTIFICATION_RESULT.qos)
        self.pub_manual = self.create_publisher(JointState, contract.MANUAL_COMMAND.name,
                                                contract.MANUAL_COMMAND.qos)

    def _create_clients(self) -> None:
        """Requests to the nodes that own things: the selector, reference, identification, and
        the parameter services."""
        self.triggers = {
            "all_stop": self.create_client(Trigger, contract.SELECTOR_ALL_STOP_SERVICE),
            "reset": self.create_client(Trigger, contract.SELECTOR_RESET_SERVICE),
            "return_to_start": self.create_client(Trigger, contract.SELECTOR_RETURN_SERVICE),
            "start": self.create_client(Trigger, contract.REFERENCE_START_SERVICE),
            "stop": self.create_client(Trigger, contract.REFERENCE_STOP_SERVICE),
            "ident_start": self.create_client(Trigger, contract.IDENTIFICATION_START_SERVICE),
            "ident_abort": self.create_client(Trigger, contract.IDENTIFICATION_ABORT_SERVICE),
        }
        self.mode_clients = {m.number: self.create_client(
            Trigger, contract.SELECTOR_MODE_SERVICE.format(n=m.number)) for m in self.table}
        self.manual_client = self.create_client(SetBool, contract.SELECTOR_MANUAL_SERVICE)
        self.tuning = TuningClient(self, (*TUNABLE_NODES, contract.REFERENCE_NODE,
                                          contract.SELECTOR_NODE), TUNABLE_NODES,
                                   self._reply, lambda page, msg: self.server.send(page, msg))

    def _serve(self, v: dict) -> None:
        """Start the web server, then lower the niceness of all threads (its own included)."""
        self.server = DeskServer(self, v["desk.host"], v["desk.port"], v["desk.token"],
                                 v["desk.frame_rate_hz"], log=self.log.info)
        try:
            url = self.server.start()
        except OSError as exc:
            raise StartupError(f"the desk cannot serve on {v['desk.host']}:{v['desk.port']}: "
                               f"{exc.strerror or exc}") from None
        # The jog's dead-man and the all-stop path run here. At the normal priority, and even at
        # nice -10, a browser drawing beside it on the two cores the 1 kHz loop shares left the
        # desk without a CPU for 0.1-0.5 s at times (a killed page's 0 V 564 ms late, an
        # all-stop 107 ms from the desk's receipt): SCHED_FIFO below the loop (desk.priority),
        # so only the loop's own threads come first; nice `nice` where the OS refuses it.
        # what start-up allocated is never scanned again: a full collection of it took 28 ms
        # of this process, at SCHED_FIFO, with the jog's dead-man waiting behind it
        freeze_heap()
        _, refused = set_fifo(v["desk.priority"]) if v["desk.priority"] else (0, "priority 0")
        if refused:
            refused_nice = renice(v["nice"])
            self.log.warning(f"{refused}: the desk runs at nice {v['nice']}"
                             + (f" -- not even that: {refused_nice}" if refused_nice else "")
                             + "; a busy browser beside it can delay the jog's dead-man")
        shown = url + ("?token=<desk.token>" if access.token_required(v["desk.host"]) else "")
        self.log.info(f"control desk on {shown} (jog dead-man {v['desk.hold_timeout_s']:g} s)")

    def close(self) -> None:
        """Stop serving; a manual command held by a page falls to 0 V first."""
        if self.dead_man.holder is not None:
            self.dead_man.release(self.dead_man.holder, time.monotonic(), "desk stopped")
            self._send_manual(0.0)
        self.server.stop()

    # ------------------------------------------------------------------ config
    def _trajectory_names(self) -> list[str]:
        try:
            tree = load_yaml(config_path("trajectories.yaml"))
            return sorted(tree.get("trajectories", {}))
        except (ConfigError, AttributeError) as exc:
            self.log.warning(f"no trajectory list for the desk: {exc}")
            return []

    # ------------------------------------------------------------------ states
    def _on_safety(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        if values != {k: v for k, v in self.safety.items() if k in values} \
                or msg.message != self.safety.get("message"):
            # a changed state the pages are shown, in the desk's log (not each 1 Hz repeat)
            self.log.info(f"selector state: mode {values.get('mode')}, stopped "
                          f"{values.get('stopped')}, manual {values.get('manual')}: {msg.message}")
        self.manual_on = values.get("manual") == "True"
        self.safety_heard_at = time.monotonic()
        self.safety = {"heard": True, "level": int.from_bytes(msg.level, "little")
                       if isinstance(msg.level, bytes) else int(msg.level),
                       "message": msg.message, **values}
        self.server.broadcast(self._state_message())

    def _on_ref_status(self, msg: String) -> None:
        self.reference_status = msg.data
        parts = msg.data.split(":")
        if len(parts) >= 2:
            name, state = parts[0], parts[1]
            window = self.feed.window
            with self.feed.lock:
                if state == "running" and (not window.tracking or window.run.trajectory != name):
                    window.run.reset(name)
                window.tracking = state == "running"
        self.server.broadcast({"type": "reference", "status": msg.data})

    def _on_progress(self, msg: String) -> None:
        self.ident_progress = msg.data
        self.server.broadcast({"type": "ident", "progress": msg.data})

    def _on_result(self, msg: String) -> None:
        self.ident_result = msg.data
        self.server.broadcast(self._ident_message())

    def _ident_message(self) -> dict:
        """The progress and, if a result came, its table (positions with their figures, SI)."""
        positions = []
        if self.ident_result:
            try:
                result = yaml.safe_load(self.ident_result) or {}
                positions = [{"x": p["position_m"], "t_crit": p["t_crit_s"], "a_osc": p["a_osc_m"],
                              "r_crit": p["r_crit_v_per_m"], "xi": p["xi"],
                              "omega_crit": p["omega_crit_rad_s"]}
                             for p in result.get("positions") or []]
            except (yaml.YAMLError, AttributeError, KeyError, TypeError) as exc:
                self.log.warning(f"identification result not shown: {exc}")
        return {"type": "ident", "progress": self.ident_progress, "positions": positions}

    def _state_message(self) -> dict:
        return {"type": "state", "safety": self.safety, "pressure_limit": self.pressure_limit,
                "jog_holder": self.dead_man.holder}

    # ------------------------------------------------------------------ the server's calls
    # (on the server's thread: hand over to the executor's thread, never touch ROS here)
    def connected(self, page: str) -> list[dict]:
        modes = [{"n": m.number, "name": m.name} for m in self.table]
        return [{"type": "hello", "page": page, "modes": modes, "trajectories": self.trajectories,
                 "jog_repeat_s": JOG_REPEAT_S, "tunable": list(TUNABLE_NODES),
                 "band_m": TRACKING_REQUIREMENT_M},
                self._state_message(),
                {"type": "reference", "status": self.reference_status},
                self._ident_message()]

    def request(self, page: str, req: Request) -> None:
        if req.op == "all_stop":   # when it came (the log's time), before it waits for the executor
            self.log.warning(f"all-stop request from {page} received")
        # stamped as it came: a jog's hold lasts hold_timeout_s from its receipt, not from when
        # the executor took it up (a frozen page's 0 V came up to 16 ms late, the hold's
        # deadline counted from the drain)
        self._requests.put((page, req, time.monotonic()))

    def disconnected(self, page: str) -> None:
        self._closed_pages.put(page)

    def frame(self, window_s: float) -> dict:
        with self.feed.lock:
            self.feed.window.window_s = window_s
            frame = self.feed.window.frame()
        heard = self.safety_heard_at
        frame["state_age_s"] = None if heard is None else round(time.monotonic() - heard, 2)
        return frame

    def jogging(self) -> bool:
        return self.dead_man.holder is not None

    def window_csv(self, window_s: float) -> str:
        with self.feed.lock:
            return window_csv(self.feed.window, window_s)

    # ------------------------------------------------------------------ requests
    def _drain_requests(self) -> None:
        now = time.monotonic()
        while True:
            try:
                page = self._closed_pages.get_nowait()
            except queue.Empty:
                break
            if self.dead_man.holder == page:
                self.dead_man.release(page, now, "page closed")
                self._send_manual(0.0)
                self.log.warning(f"{page} closed while holding the jog: manual command 0 V")
        while True:
            try:
                page, req, received = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                self._handle(page, req, received)
            except Exception as exc:  # noqa: BLE001 -- one bad request must not end the desk
                self.log.error(f"request {req.op} from {page} failed: {exc!r}")
                self._reply(page, req.op, False, f"desk error: {exc}")

    def _reply(self, page: str, op: str, ok: bool, message: str, **extra) -> None:
        self.server.send(page, {"type": "reply", "op": op, "ok": ok, "message": message, **extra})

    def _call_trigger(self, page: str, op: str, client, label: str) -> None:
        if not client.service_is_ready():
            self._reply(page, op, False, f"{label}: {client.srv_name} is not available")
            return
        fut = client.call_async(Trigger.Request())
        fut.add_done_callback(lambda f: self._reply(page, op, *_reply_text(f.result())))

    def _handle(self, page: str, req: Request, received: float) -> None:
        """One page's request, `received` at that monotonic time [s]."""
        op = req.op
        if op in self.triggers:
            if op == "all_stop":
                self.log.warning(f"all-stop requested from the desk ({page})")
            self._call_trigger(page, op, self.triggers[op], op.replace("_", " "))
        elif op == "mode":
            self._call_trigger(page, op, self.mode_clients[req["n"]], f"mode {req['n']}")
        elif op == "manual":
            if not self.manual_client.service_is_ready():
                self._reply(page, op, False, "the selector's manual service is not available")
                return
            if req["on"]:
                self._send_manual(0.0)       # the first manual command is 0 V, never a jump
            fut = self.manual_client.call_async(SetBool.Request(data=req["on"]))
            fut.add_done_callback(lambda f: self._reply(page, op, *_reply_text(f.result())))
        elif op == "jog":
            problem = self.dead_man.hold(page, req["u"], received)
            if problem:
                self._reply(page, op, False, problem)
            if not self.manual_on and not problem:
                self._reply(page, op, False, "manual override is off: take manual first")
            self._send_manual_if_changed(received)
        elif op == "jog_release":
            self.dead_man.release(page, received)
            self._send_manual_if_changed(received)
        elif op == "trajectory":
            self.tuning.set(page, op, contract.REFERENCE_NODE,
                             [Parameter("trajectory", Parameter.Type.STRING, req["name"])])
        elif op == "params":
            self.tuning.send_table(page, req["node"])
        elif op == "set_param":
            self.tuning.set_from_page(page, req["node"], req["name"], req["value"])
        else:
            self._reply(page, op, False, f"{op} is not handled here")

    # ------------------------------------------------------------------ manual command
    def _send_manual(self, u: float) -> None:
        self.pub_manual.publish(messages.pump_voltage_msg(u, self.get_clock().now().nanoseconds))
        self.manual_sent = u

    def _send_manual_if_changed(self, now: float) -> None:
        u = self.dead_man.command(now)
        if self.manual_on and u != self.manual_sent:
            self._send_manual(u)

    def _dead_man_tick(self) -> None:
        self._drain_requests()   # holds that came before this tick count before it is judged
        now = time.monotonic()
        held_before = self.dead_man.holder
        u = self.dead_man.command(now)
        if held_before is not None and self.dead_man.holder is None:
            self.log.warning(f"jog of {held_before} not repeated for "
                             f"{self.dead_man.hold_timeout_s:g} s: manual command 0 V")
            self._send_manual(0.0)
            self.server.broadcast(self._state_message())
            return
        if not self.manual_on:
            return
        # while manual is on, the command goes out every manual_period_s (the selector's own
        # dead-man needs it repeated) and at once on a change
        if u != self.manual_sent or not hasattr(self, "_last_manual_wall") \
                or now - self._last_manual_wall >= self._manual_period:
            self._send_manual(u)
            self._last_manual_wall = now

    def _slow_tick(self) -> None:
        if self.pressure_limit is None:
            if self.tuning.ready(contract.SELECTOR_NODE):
                fut = self.tuning.clients[contract.SELECTOR_NODE].get_parameters(
                    ["safety.pressure_limit"])
                fut.add_done_callback(self._got_pressure_limit)

    def _got_pressure_limit(self, fut) -> None:
        try:
            values = fut.result().values
            self.pressure_limit = float(parameter_value_to_python(values[0]))
        except Exception as exc:  # noqa: BLE001 -- asked again next second
            self.log.warning(f"pressure limit not read from the selector: {exc!r}",
                             throttle_duration_sec=10.0)
            return
        self.server.broadcast(self._state_message())


def main(args=None) -> int:
    return run_node(ControlDeskNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
