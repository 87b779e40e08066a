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


def node_echo():
    """Where started nodes' output goes: HYD_TEST_ECHO=<file> appends it there (for looking
    into a failure), else it is kept only in memory (NodeProcess.output())."""
    path = os.environ.get("HYD_TEST_ECHO")
    return open(path, "a") if path else None
