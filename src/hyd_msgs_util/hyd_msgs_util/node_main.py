"""The standard `main()` of a hyd-rig node: init, build, spin, clean shutdown, clear exit codes.

Exit codes: 0 after SIGINT/SIGTERM or a normal end, 2 for a configuration error (the message names
the file and key), 1 for anything unexpected. rclpy 7 installs handlers for SIGINT and SIGTERM that
shut the context down, so spinning ends with ExternalShutdownException; both are a normal stop.
"""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from .config_files import ConfigError
from .rig_errors import StartupError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIG = 2


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None,
             name: str = "hyd-rig node") -> int:
    """Create the node with `factory`, spin it until shutdown (or until its `done` Future
    completes), return the process exit code."""
    rclpy.init(args=args)
    node: Optional[Node] = None
    code = EXIT_OK
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        done = getattr(node, "done", None)  # a node that finishes by itself sets this Future
        if done is not None:
            executor.spin_until_future_complete(done)
        else:
            executor.spin()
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
            node.destroy_node()
        rclpy.try_shutdown()
    return code
