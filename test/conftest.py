"""Test-session set-up shared by every test: DDS isolation and the built workspace on the path.

Tests that use DDS run in a ROS domain of their own, discover only on localhost, and log into a
temporary directory; this is set before rclpy is imported anywhere in the session.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOMAIN_ID = 1 + os.getpid() % 100
_LOG_DIR = tempfile.mkdtemp(prefix="hyd-rig-test-ros-log-")
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_LOG_DIR"] = _LOG_DIR
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
os.environ.pop("HYD_RIG_CONFIG_DIR", None)
sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest  # noqa: E402


def pytest_report_header(config):
    return [f"hyd-rig: ROS_DOMAIN_ID={DOMAIN_ID}, discovery LOCALHOST, ROS_LOG_DIR={_LOG_DIR}",
            f"AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '(unset: run test/run_tests.sh)')}"]


@pytest.fixture(scope="session")
def ros():
    """rclpy initialised once for the session (in this test process)."""
    import rclpy
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture
def probe(ros):
    """A test-side ROS node with helpers to publish, collect and wait (see rig_testing.Probe)."""
    from rig_testing import Probe
    p = Probe()
    yield p
    p.close()


FULL_RUN = os.environ.get("HYD_TEST_FULL") == "1"
"""HYD_TEST_FULL=1: the sets the default run leaves out for its 10-minute budget run too."""


def node_echo():
    """Where started nodes' output goes: HYD_TEST_ECHO=<file> appends it there (for looking
    into a failure), else it is kept only in memory (NodeProcess.output())."""
    path = os.environ.get("HYD_TEST_ECHO")
    return open(path, "a") if path else None


@pytest.fixture
def processes():
    """Node processes started by a test; all stopped (SIGINT, then harder) at its end."""
    from hyd_msgs_util.launcher import ProcessGroup
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    yield group
    group.stop_all()
