"""The standard `main()` of a hyd-rig node: init, build, spin, clean shutdown, clear exit codes.

Exit codes: 0 after SIGINT/SIGTERM or a normal end, 2 for a configuration error (the message names
the file and key), 1 for anything unexpected or work left incomplete (a node's `failed`, e.g. a
recording cut by a full disk). Signals: rclpy's own handlers shut the context down
*and* raise KeyboardInterrupt inside whatever callback runs (a half-done publish, a FATAL log);
instead, `init_with_signal_stop` installs handlers for SIGINT and SIGTERM that only ask the spin
loop to end, and the node is torn down after its last callback has finished.

Executor: $HYD_RIG_EXECUTOR selects it -- "events" (default) or "single". Measured here (see
README, Benchmarks): rclpy.experimental's EventsExecutor runs a 1 kHz publish+subscribe node at
about half the CPU of the SingleThreadedExecutor and keeps a 1 kHz timer closer to its rate; its
blocking spin() ignores SIGINT and SIGTERM, so every node spins with spin_once(0.1) in a loop
that checks rclpy.ok() -- that stops cleanly on both signals with either executor.
MultiThreadedExecutor is not offered: it ran a 1 kHz timer at 10 Hz and 100 % CPU here.

Real time: a node that declares the loop's `realtime.*` parameters (loop_params) is raised to
SCHED_FIFO on its CPU with locked memory (realtime.py) UP_AFTER_S after it is up; the outcome is
logged once (a refusal by the OS as a warning) and the node runs on either way.
"""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import os
import signal
import threading
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

from .config_files import ConfigError, config_path
from .realtime import PENDING, freeze_heap, locked_now, raise_to_realtime, set_process_state
from .loop_params import CPU_AFFINITY, LOCK_MEMORY, PACED_LOCKSTEP, PRIORITY
from .rig_errors import StartupError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIG = 2


EXECUTOR_ENV = "HYD_RIG_EXECUTOR"
EXECUTORS = ("events", "single")


def make_executor(kind: Optional[str] = None) -> Executor:
    """The executor named by `kind` or $HYD_RIG_EXECUTOR (default: events)."""
    kind = kind or os.environ.get(EXECUTOR_ENV, "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"${EXECUTOR_ENV} must be one of {EXECUTORS}, got {kind!r}")


STOP = threading.Event()
"""Set by SIGINT/SIGTERM (see init_with_signal_stop): the spin loops end."""


def _request_stop(signum, frame) -> None:
    STOP.set()


DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DISCOVERY_DEFAULT = "LOCALHOST"
DISCOVERY_SEGMENT = "SUBNET"
STATIC_PEERS_ENV = "ROS_STATIC_PEERS"
RMW_OWN_RANGE = "SYSTEM_DEFAULT"
"""The range rmw is told when the localhost profile configures the participant itself."""


DDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
DDS_PROFILES_FILE = "fastdds_profiles.xml"
DDS_LOCALHOST_PROFILES_FILE = "fastdds_localhost.xml"
BUILTIN_TRANSPORTS_ENV = "FASTDDS_BUILTIN_TRANSPORTS"
UDP_ONLY = "UDPv4"
"""Fast DDS's built-in transports on the segment: UDP only, no shared memory."""


def default_discovery_to_localhost() -> str:
    """Discovery range for this process: $ROS_AUTOMATIC_DISCOVERY_RANGE if the operator set it
    (SUBNET for a rig PC on the lab network), else LOCALHOST -- a graph that drives 157 kN must not
    pick up commands from a colleague's machine by default (Jazzy's own default is SUBNET).
    Also the middleware's profile (default_dds_profiles). Read by the middleware at rclpy.init,
    so it must be called before that. Returns the range the process keeps to (LOCALHOST also
    when rmw is told SYSTEM_DEFAULT for it, see default_dds_profiles)."""
    wanted = os.environ.setdefault(DISCOVERY_ENV, DISCOVERY_DEFAULT)
    if _is_localhost_profile(default_dds_profiles(wanted)):
        # (also in a child of such a process: SYSTEM_DEFAULT and this file, inherited)
        os.environ[DISCOVERY_ENV] = RMW_OWN_RANGE
        return DISCOVERY_DEFAULT
    if wanted == DISCOVERY_SEGMENT:
        # rmw takes Fast DDS's own transports here, which honour this: UDP among the processes
        # of one machine too, as on the loopback (the shared-memory stall: fastdds_localhost.xml)
        os.environ.setdefault(BUILTIN_TRANSPORTS_ENV, UDP_ONLY)
    return wanted


def default_dds_profiles(discovery: str = "") -> str:
    """Fast DDS's XML profile for this process: $FASTRTPS_DEFAULT_PROFILES_FILE if the operator
    set it, else one of config/: on one machine (`discovery` LOCALHOST, no static peers)
    fastdds_localhost.xml -- UDP on the loopback instead of rmw's shared memory, whose port
    health check stalled the loop 333 ms when a reader joined (why, in the file) -- otherwise
    fastdds_profiles.xml (reliable writers repair a lost datagram within ~60 ms instead of 3 s:
    why, in the file). '' if the file is not there (Fast DDS's own defaults)."""
    if DDS_PROFILES_ENV not in os.environ:
        alone = discovery == DISCOVERY_DEFAULT and not os.environ.get(STATIC_PEERS_ENV, "").strip()
        try:
            os.environ[DDS_PROFILES_ENV] = str(config_path(
                DDS_LOCALHOST_PROFILES_FILE if alone else DDS_PROFILES_FILE))
        except ConfigError:
            return ""
    return os.environ[DDS_PROFILES_ENV]


def _is_localhost_profile(path: str) -> bool:
    try:
        return bool(path) and path == str(config_path(DDS_LOCALHOST_PROFILES_FILE))
    except ConfigError:
        return False


def init_with_signal_stop(args=None) -> None:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM set STOP instead.
    Discovery defaults to localhost (default_discovery_to_localhost)."""
    from rclpy.signals import SignalHandlerOptions
    default_discovery_to_localhost()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)


UP_AFTER_S = 0.5
"""A loop node counts as up this long after its constructor returned: by then its first
discovery traffic is through, and raising it to a real-time priority starves nobody's start-up."""


def spin_until_shutdown(executor: Executor, done=None,
                        when_up: Optional[Callable[[], None]] = None) -> None:
    """Spin until a stop is requested (signal), rclpy shuts down, or the Future `done` completes;
    `when_up` is called once, UP_AFTER_S after the spinning began. Each call spins for at most
    0.1 s -- often enough to notice a signal -- and handles every event of that time inside the
    executor (spin_once returned to Python after every event: ~2 % of a core more per 1 kHz
    topic, measured here)."""
    up_at = time.monotonic() + UP_AFTER_S if when_up is not None else None
    until = Future()
    if done is not None:
        done.add_done_callback(lambda _: until.done() or until.set_result(None))
    # A stop completes the spin's Future from inside the executor: the EventsExecutor's timed
    # spin does not return while events keep coming, and in a composed lockstep loop every
    # callback makes the next event -- SIGINT went unheeded there (a paced composed graph ran
    # on until SIGKILL; the unpaced one took 2 s). `when_up` is called from there too, for the
    # same reason (called after the spin returned, it never ran in a composed lockstep graph:
    # its realtime diagnostic stayed "pending").
    nodes = executor.get_nodes()
    due = [when_up]

    def up_if_due() -> None:
        if due[0] is not None and time.monotonic() >= up_at:
            f, due[0] = due[0], None
            f()

    def tick() -> None:
        if STOP.is_set() and not until.done():
            until.set_result(None)
        up_if_due()

    stop_timer = None
    if nodes:
        stop_timer = nodes[0].create_timer(0.1, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while not STOP.is_set() and rclpy.ok() and not until.done():
            executor.spin_until_future_complete(until, timeout_sec=0.1)
            up_if_due()   # (an executor without nodes has no timer)
    finally:
        if stop_timer is not None:
            nodes[0].destroy_timer(stop_timer)


def paced_by_the_simulator(node: Node) -> bool:
    """True for a node whose loop a lockstep simulator paces as fast as the graph answers (its
    `lockstep` or `use_sim_time` parameter set, and not `realtime.paced_lockstep`): it has no
    real time to keep, and at SCHED_FIFO a flat-out lockstep loop starves everything else --
    seen: on two cores a test process's service reply waited > 20 s behind a lockstep simulator
    and selector at priority 50 -- and runs slower on one core than at the normal priority (10 s
    of rig time in 7.8 s against 6.1-7.0 s). A lockstep paced to real time
    (`realtime.paced_lockstep`) spends what real time spends, and keeps its scheduling: at the
    normal priority, beside a browser and the desk (SCHED_FIFO 10), its rig ran at 0.45 of real
    time."""
    if node.has_parameter(PACED_LOCKSTEP) and node.get_parameter(PACED_LOCKSTEP).value is True:
        return False
    return any(node.has_parameter(p) and node.get_parameter(p).value is True
               for p in ("lockstep", "use_sim_time"))


def realtime_request(node: Node) -> Optional[tuple[int, bool, list[int]]]:
    """(priority, lock memory, CPU affinity) a loop node asks for (its realtime.* parameters),
    or None for a node that has none (an observer). A loop paced by a lockstep simulator
    (paced_by_the_simulator) runs at the normal priority on any CPU, whatever they say."""
    if not node.has_parameter(PRIORITY):
        return None
    if paced_by_the_simulator(node):
        return 0, False, []
    return (int(node.get_parameter(PRIORITY).value), bool(node.get_parameter(LOCK_MEMORY).value),
            [int(c) for c in node.get_parameter(CPU_AFFINITY).value])


def raise_when_up(node: Node) -> Optional[Callable[[], None]]:
    """For a loop node (None for an observer): its memory locked and its heap frozen now, before
    it answers a single sample -- both take a moment in which the process answers nothing (seen:
    a watchdog trip when a restarted controller locked 0.8 GiB mid-loop) -- and the `when_up` callback that
    raises it to its priority on its CPUs as its realtime.* parameters ask. The outcome goes to
    the node's log once, a refusal as a warning, and is kept as the
    process's realtime diagnostic (realtime.diagnostic_values: PENDING until then)."""
    request = realtime_request(node)
    if request is None:
        return None
    priority, lock, affinity = request
    set_process_state(PENDING)
    locked = locked_now(lock)
    if priority or lock:
        freeze_heap()   # now, not when raised: by then the node may be answering samples

    def apply() -> None:
        report = raise_to_realtime(priority, False, affinity, freeze=False) + locked
        set_process_state(report.text())
        if paced_by_the_simulator(node):
            node.get_logger().info("lockstep: normal scheduling on any CPU (paced by the "
                                   "simulator, no real time to keep)")
        elif report.refused:
            node.get_logger().warning(
                f"real-time scheduling refused by the OS, running on at normal priority: "
                f"{report.text()}")
        else:
            node.get_logger().info(f"real time: {report.text()}")
    return apply


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None,
             name: str = "hyd-rig node") -> int:
    """Create the node with `factory`, spin it until shutdown (or until its `done` Future
    completes), return the process exit code."""
    init_with_signal_stop(args)
    node: Optional[Node] = None
    code = EXIT_OK
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        # a node that finishes by itself (`done` Future) ends the spin too
        done = getattr(node, "done", None)
        spin_until_shutdown(executor, done, raise_when_up(node))
        if done is not None and done.done() and done.exception() is not None:
            raise done.exception()  # a node that failed in a thread of its own ends with it
    except (ConfigError, StartupError) as exc:
        print(f"{name}: configuration error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 -- last resort: say what killed the node
        if not rclpy.ok():
            # A signal shut the context down while a callback was running (its publish then
            # fails): that is an ordinary stop, not a crash.
            pass
        else:
            print(f"{name}: stopped by an unexpected error: {exc!r}", file=sys.stderr, flush=True)
            code = EXIT_FAILURE
            raise
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            failed = getattr(node, "failed", "")
            if failed and code == EXIT_OK:
                # a node whose work is incomplete (a recording cut by a full disk) must not
                # look like a clean run to whoever started it
                print(f"{name}: ended incomplete: {failed}", file=sys.stderr, flush=True)
                code = EXIT_FAILURE
            node.destroy_node()
        rclpy.try_shutdown()
    return code
