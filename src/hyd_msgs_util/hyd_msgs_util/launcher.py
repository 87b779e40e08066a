"""Starting and stopping hyd-rig nodes as separate processes, the way `ros2 run` finds them.

`ros2 run <pkg> <exe>` looks for `<prefix>/lib/<pkg>/<exe>` in the prefixes on AMENT_PREFIX_PATH
that carry the marker `share/ament_index/resource_index/packages/<pkg>`. `find_executable` does the
same, so what runs here is what a native Jazzy user runs. `NodeProcess` starts one node, prefixes
its output lines with the node's name, and stops it the way an operator would: SIGINT, then SIGTERM,
then SIGKILL if it does not end in time. `ProcessGroup` stops all its processes in reverse order,
also when the launcher itself is interrupted. Used by the main job and by the tests.
"""
from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Mapping, Optional, Sequence

MARKER_DIR = Path("share") / "ament_index" / "resource_index" / "packages"


class LaunchError(RuntimeError):
    """A node could not be found or started."""


def find_executable(package: str, executable: str, prefixes: Optional[str] = None) -> Path:
    """Path of `executable` of `package` exactly where `ros2 run` looks for it."""
    path_list = prefixes if prefixes is not None else os.environ.get("AMENT_PREFIX_PATH", "")
    searched = []
    for prefix in [p for p in path_list.split(os.pathsep) if p]:
        if not (Path(prefix) / MARKER_DIR / package).is_file():
            continue
        candidate = Path(prefix) / "lib" / package / executable
        searched.append(str(candidate))
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    if not searched:
        raise LaunchError(f"package {package!r} not found on AMENT_PREFIX_PATH "
                          f"(did you source install/setup.bash?)")
    raise LaunchError(f"no executable {executable!r} in package {package!r} (looked at "
                      f"{', '.join(searched)})")


class NodeProcess:
    """One node running as its own process."""

    def __init__(self, package: str, executable: str, ros_args: Sequence[str] = (),
                 name: Optional[str] = None, env: Optional[Mapping[str, str]] = None,
                 echo: Optional[IO[str]] = sys.stdout, args: Sequence[str] = (),
                 prefix: Sequence[str] = ()):
        self.package, self.executable = package, executable
        self.name = name or executable
        self.path = find_executable(package, executable)
        # `prefix`: a command that runs the node, e.g. `ip netns exec rig` (a test's second
        # host); it must exec the node in its place, so that the signals reach the node
        cmd = [*prefix, str(self.path), *args]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        self.command = cmd
        self.lines: collections.deque[str] = collections.deque(maxlen=2000)
        self._echo = echo
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
            env=dict(env) if env is not None else None, start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            with self._lock:
                self.lines.append(line)
            if self._echo is not None:
                print(f"[{self.name}] {line}", file=self._echo, flush=True)

    def output(self) -> str:
        """Everything the process printed so far (last 2000 lines)."""
        with self._lock:
            return "\n".join(self.lines)

    def wait_for_output(self, text: str, timeout: float) -> bool:
        """True once `text` appears in the output, False after `timeout` seconds or if it exits."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    @property
    def returncode(self) -> Optional[int]:
        return self.proc.poll()

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: Optional[float] = None) -> Optional[int]:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def send(self, sig: int) -> None:
        if self.running():
            self.proc.send_signal(sig)

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each given `timeout` / 2 seconds; the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            if not self.running():
                break
            self.send(sig)
            if self.wait(timeout / 2) is not None:
                break
        if self.running():
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._reader.join(timeout=2.0)
        return self.proc.returncode


class ProcessGroup:
    """Several node processes, stopped together in reverse start order; `prefix` runs each
    (NodeProcess)."""

    def __init__(self, env: Optional[Mapping[str, str]] = None, echo: Optional[IO[str]] = sys.stdout,
                 prefix: Sequence[str] = ()):
        self.env = env
        self.echo = echo
        self.prefix = tuple(prefix)
        self.nodes: list[NodeProcess] = []

    def start(self, package: str, executable: str, ros_args: Sequence[str] = (),
              name: Optional[str] = None, args: Sequence[str] = ()) -> NodeProcess:
        node = NodeProcess(package, executable, ros_args, name, self.env, self.echo, args,
                           self.prefix)
        self.nodes.append(node)
        return node

    def stop_all(self, timeout: float = 5.0) -> dict[str, int]:
        codes = {}
        for node in reversed(self.nodes):
            codes[node.name] = node.stop(timeout)
        return codes

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def param_args(values: Mapping[str, object]) -> list[str]:
    """`-p name:=value` ROS arguments for a mapping (bools lower case, lists in YAML form)."""
    out = []
    for k, v in values.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            text = "[" + ",".join(str(x) for x in v) + "]"
        else:
            text = str(v)
        out += ["-p", f"{k}:={text}"]
    return out
