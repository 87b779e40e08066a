"""DDS isolation of a test session, and the settings every test module shares.

Imported first by conftest.py, before rclpy is imported anywhere in the session: tests that use
DDS run in a ROS domain of their own (by process id), discover only on localhost, and log into a
temporary directory.
"""
from __future__ import annotations

import os
import tempfile

DOMAIN_ID = 1 + os.getpid() % 100
LOG_DIR = tempfile.mkdtemp(prefix="hyd-rig-test-ros-log-")
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_LOG_DIR"] = LOG_DIR
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
os.environ.pop("HYD_RIG_CONFIG_DIR", None)

FULL_RUN = os.environ.get("HYD_TEST_FULL") == "1"
"""HYD_TEST_FULL=1: the sets the default run leaves out for its time budget run too."""
DESK_RUN = os.environ.get("HYD_TEST_DESK") == "1"
"""HYD_TEST_DESK=1: the control desk's browser tests and its benchmark's short mode run too. Out
of the default run for now (issue 14 is open on it): alone they pass; in a full fresh-clone run
here the graph in real time beside the desk and two headless browsers stalled past the selector's
50 ms watchdog (61 ms, 54 ms: latched before the all-stop, jog and dead-man tests and in
bench_desk) -- the loop does not keep real time on two cores with the desk's browsers open."""


def node_echo():
    """Where started nodes' output goes: HYD_TEST_ECHO=<file> appends it there (for looking
    into a failure), else it is kept only in memory (NodeProcess.output())."""
    path = os.environ.get("HYD_TEST_ECHO")
    return open(path, "a") if path else None
