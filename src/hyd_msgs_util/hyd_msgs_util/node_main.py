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
"""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import os
import signal
import threading

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from .config_files import ConfigError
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


def default_discovery_to_localhost() -> str:
    """Discovery range for this process: $ROS_AUTOMATIC_DISCOVERY_RANGE if the operator set it
    (SUBNET for a rig PC on the lab network), else LOCALHOST -- a graph that drives 157 kN must not
    pick up commands from a colleague's machine by default (Jazzy's own default is SUBNET).
    Read by the middleware at rclpy.init, so it must be called before that."""
    return os.environ.setdefault(DISCOVERY_ENV, DISCOVERY_DEFAULT)


def init_with_signal_stop(args=None) -> None:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM set STOP instead.
    Discovery defaults to localhost (default_discovery_to_localhost)."""
    from rclpy.signals import SignalHandlerOptions
    default_discovery_to_localhost()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)


def spin_until_shutdown(executor: Executor, done=None) -> None:
    """Spin until a stop is requested (signal), rclpy shuts down, or the Future `done` completes.
    spin_once with a timeout returns to Python often enough to notice a signal within 0.1 s."""
    while not STOP.is_set() and rclpy.ok() and (done is None or not done.done()):
        executor.spin_once(timeout_sec=0.1)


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
        spin_until_shutdown(executor, done)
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
