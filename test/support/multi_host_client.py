"""What the multi-host test runs on a host of its own (a network namespace, test/support/netns.py):
the operator's session on the control PC, a watcher of the outputs on the rig PC, a bystander,
and a UDP ping-pong. One JSON object per line on stdout, so that the test reads the figures.

    python multi_host_client.py run TRAJ... [--sim K=V ...]   figures of each run (RigSession)
    python multi_host_client.py move TRAJ                     a long run the test cuts: the loss
                                                              as the control side sees it
    python multi_host_client.py recover TRAJ                  reset the watchdog trip, run again
    python multi_host_client.py watch SECONDS                 (rig side) the pump voltage the
                                                              selector sends, and its stops
    python multi_host_client.py peek SECONDS                  the topics this host discovers
    python multi_host_client.py echo PORT / ping HOST PORT N  UDP round trips across the link

Times are time.monotonic() [s]: the same clock in every namespace of the machine.
"""
from __future__ import annotations

import argparse
import json
import socket
import sys
import time

import numpy as np


def say(**fields) -> None:
    print(json.dumps(fields), flush=True)


def _session(args):
    import rclpy
    from hyd_backstepping.experiments.session import RigSession
    from hyd_msgs_util.node_main import default_discovery_to_localhost

    default_discovery_to_localhost()      # the test sets SUBNET: the segment, not localhost
    rclpy.init()
    return RigSession("multi_host_session")


def _trajectories():
    from hyd_backstepping.reference.trajectories import load_trajectory_file
    from hyd_msgs_util.config_files import config_path
    return load_trajectory_file(config_path("trajectories.yaml"))


def _selector_latency(session) -> dict:
    """The selector's newest loop-latency report (command_age_*_ms), collected on the session's node."""
    from diagnostic_msgs.msg import DiagnosticArray
    from hyd_msgs_util import contract, diagnostics
    latest: dict = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("selector:"):
                values = diagnostics.values_of(st)
                if "command_age_p50_ms" in values:
                    latest.clear()
                    latest.update({k: float(v) for k, v in values.items()
                                   if k.startswith("command_age_")})
    session.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, on_diag,
                                     contract.DIAGNOSTICS.qos)
    return latest


def _figures(r) -> dict:
    return dict(name=r.name, max_error_m=r.max_error, rms_error_m=r.rms_error, max_u_v=r.max_u,
                faults=r.faults, missing=r.missing, wall_s=r.wall_s)


def cmd_run(args) -> int:
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_msgs_util import contract
    trajectories = _trajectories()
    session = _session(args)
    latency = _selector_latency(session)
    try:
        session.wait_for_graph()
        if args.sim:
            values = {k: float(v) for k, v in (kv.split("=", 1) for kv in args.sim)}
            session._set(session.parameters_of(contract.SIMULATOR_NODE), contract.SIMULATOR_NODE,
                         values, 30.0)
        session.prepare_rig(LOAD_PRESSURE)
        for name in args.trajectories:
            r = session.run_trajectory(trajectories[name])
            session._pause(1.2)   # the selector's next report (1 Hz) covers the run's end
            say(event="run", **_figures(r), latency=dict(latency))
        session.idle()
    finally:
        session.close()
    return 0


def cmd_move(args) -> int:
    """Start a long run and report what the control side sees once the samples stop: when the
    last truth batch came, and the selector's all-stop once its state crosses again."""
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_backstepping.experiments.errors import AllStopDuringRun
    from hyd_msgs_util import contract
    from trajectory_msgs.msg import JointTrajectory
    traj = _trajectories()[args.trajectories[0]]
    session = _session(args)
    heard = {"at": time.monotonic()}
    session.node.create_subscription(JointTrajectory, contract.GROUND_TRUTH.name,
                                     lambda m: heard.update(at=time.monotonic()),
                                     contract.GROUND_TRUTH.qos)
    try:
        session.wait_for_graph()
        session.prepare_rig(LOAD_PRESSURE)
        lost_said = False

        def watch() -> bool:
            nonlocal lost_said
            if not lost_said and time.monotonic() - heard["at"] > args.loss_s:
                lost_said = True
                say(event="samples_lost", t=time.monotonic(), last_heard=heard["at"])
            return False
        session.start_trajectory(traj)
        say(event="moving", t=time.monotonic())
        try:
            # run_trajectory's own checks (the selector's stop, the reference's status) in the
            # loop, plus the loss watch
            end = time.monotonic() + args.timeout
            while time.monotonic() < end:
                watch()
                session._pause(0.05)
                if session.safety.get("stopped") == "True":
                    raise AllStopDuringRun(traj.name, session.safety.get("cause", ""),
                                           session.stop_code)
            say(event="no_stop", t=time.monotonic())
            return 1
        except AllStopDuringRun as exc:
            say(event="all_stop", t=time.monotonic(), code=exc.code.value, cause=exc.cause,
                samples_lost=lost_said)
            return 0
    finally:
        session.close()


def cmd_recover(args) -> int:
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_msgs_util.stop_causes import StopCause
    trajectories = _trajectories()
    session = _session(args)
    latency = _selector_latency(session)
    try:
        session.wait_for_nodes(["plant_sim", "selector", "reference", session.controller])
        session.prepare_rig(LOAD_PRESSURE, reset=(StopCause.WATCHDOG,))
        say(event="reset", resets=[[c.value, cause] for c, cause in session.resets])
        for name in args.trajectories:
            r = session.run_trajectory(trajectories[name])
            session._pause(1.2)   # the selector's next report (1 Hz) covers the run's end
            say(event="run", **_figures(r), latency=dict(latency))
        session.idle()
    finally:
        session.close()
    return 0


def cmd_watch(args) -> int:
    """Every change between 0 V and not-0 V of the pump voltage the selector sends, and every
    all-stop it reports, with its time, for `seconds` (or until stdin closes)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from hyd_msgs_util import contract, diagnostics, messages
    from hyd_msgs_util.node_main import default_discovery_to_localhost
    default_discovery_to_localhost()
    rclpy.init()
    node = Node("multi_host_watch")
    state = {"zero": None, "stopped": None}

    def on_u(data: bytes) -> None:
        _, u = messages.pump_voltage_from_bytes(data)
        zero = u == 0.0
        if zero != state["zero"]:
            state["zero"] = zero
            say(event="u_zero" if zero else "u_live", t=time.monotonic(), u=u)

    def on_state(msg: DiagnosticStatus) -> None:
        values = diagnostics.values_of(msg)
        stopped = values.get("stopped") == "True"
        if stopped != state["stopped"]:
            state["stopped"] = stopped
            say(event="stopped" if stopped else "running", t=time.monotonic(),
                cause=values.get("cause", ""), code=values.get("cause_code", ""))
    node.create_subscription(JointState, contract.PUMP_VOLTAGE.name, on_u, contract.PUMP_VOLTAGE.qos,
                             raw=True)
    node.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name, on_state,
                             contract.SAFETY_STATE.qos)
    say(event="watching", t=time.monotonic())
    end = time.monotonic() + args.seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def cmd_peek(args) -> int:
    """The graph's topics this host discovers within `seconds` (none of its own)."""
    import rclpy
    from rclpy.node import Node
    from hyd_msgs_util.node_main import default_discovery_to_localhost
    default_discovery_to_localhost()
    rclpy.init()
    node = Node("multi_host_bystander")
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    own = {"/rosout", "/parameter_events"}
    topics = sorted(n for n, _ in node.get_topic_names_and_types() if n not in own)
    nodes = sorted(n for n in node.get_node_names() if n != node.get_name())
    say(event="peek", topics=topics, nodes=nodes)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def cmd_echo(args) -> int:
    """Answer every UDP datagram on `port` with itself, until `seconds` pass."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", args.port))
        s.settimeout(0.2)
        say(event="echoing", port=args.port)
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            try:
                data, peer = s.recvfrom(2048)
            except socket.timeout:
                continue
            s.sendto(data, peer)
    return 0


def cmd_ping(args) -> int:
    """`count` UDP round trips of a sample-sized datagram (JointState of a sample: ~200 bytes) to
    host:port, one per ms as the loop sends; their median, 99th percentile and max [ms]."""
    rtts, lost = [], 0
    payload = bytes(200)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(0.5)
        for i in range(args.count):
            t0 = time.perf_counter()
            s.sendto(payload, (args.host, args.port))
            try:
                s.recvfrom(2048)
            except socket.timeout:
                lost += 1
                continue
            rtts.append(time.perf_counter() - t0)
            time.sleep(max(0.0, 0.001 - (time.perf_counter() - t0)))
    ms = np.array(rtts) * 1e3
    say(event="ping", count=len(rtts), lost=lost, p50_ms=float(np.median(ms)) if len(ms) else None,
        p99_ms=float(np.percentile(ms, 99)) if len(ms) else None,
        max_ms=float(ms.max()) if len(ms) else None)
    return 0 if len(ms) else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "move", "recover"):
        p = sub.add_parser(name)
        p.add_argument("trajectories", nargs="+")
        p.add_argument("--sim", nargs="*", default=[], metavar="K=V",
                       help="simulator parameters set before the runs")
        p.add_argument("--loss-s", type=float, default=0.1,
                       help="move: the samples lost after this long without one [s]")
        p.add_argument("--timeout", type=float, default=60.0)
    for name in ("watch", "peek"):
        sub.add_parser(name).add_argument("seconds", type=float)
    p = sub.add_parser("echo")
    p.add_argument("port", type=int)
    p.add_argument("--seconds", type=float, default=60.0)
    p = sub.add_parser("ping")
    p.add_argument("host")
    p.add_argument("port", type=int)
    p.add_argument("count", type=int)
    args = parser.parse_args(argv)
    return globals()[f"cmd_{args.command}"](args)


if __name__ == "__main__":
    sys.exit(main())
