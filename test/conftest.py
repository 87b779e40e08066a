"""Fixtures shared by every test (the groups: unit/, node/, graph/, faults/, install/; helpers in
support/, a package on the path by pytest.ini). DDS isolation comes first: support/isolation.py.
"""
from __future__ import annotations

import gc
import os
import time

from support.isolation import DOMAIN_ID, LOG_DIR, node_echo  # first: before rclpy anywhere

import pytest  # noqa: E402



def pytest_report_header(config):
    return [f"hyd-rig: ROS_DOMAIN_ID={DOMAIN_ID}, discovery LOCALHOST, ROS_LOG_DIR={LOG_DIR}",
            f"AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '(unset: run test/run_tests.sh)')}"]


@pytest.fixture(autouse=True)
def no_collector_pause():
    """Python's cyclic garbage collector off while a test runs, on again between tests. The test
    process plays rig, controller or operator for the nodes under test at the normal priority,
    and by the node group it holds every module the unit tests imported: a full collection there
    took 100-140 ms on an idle machine (gc.callbacks, measured), over 200 ms in CI -- the 0.2 s
    watchdogs then tripped on the test's own silence (a 203 ms 'controller command stale' in
    place of the over-pressure trip under test). The nodes freeze their heaps once up
    (realtime.freeze_heap); what a test leaves in cycles is collected after it."""
    gc.disable()
    yield
    gc.enable()


@pytest.fixture(autouse=True)
def trace_load(request):
    """HYD_TEST_TRACE=<file>: one line per test with what the run carries along (for looking into
    failures that only full runs show): the test process's CPU seconds and threads, processes
    other than the test's own shell still alive, the load average."""
    path = os.environ.get("HYD_TEST_TRACE")
    if not path:
        yield
        return
    import threading
    t0, c0 = time.monotonic(), time.process_time()
    yield
    others = []
    for pid in os.listdir("/proc"):
        if pid.isdigit() and int(pid) != os.getpid():
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()
                stat = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if "python" in cmd or "chrom" in cmd:
                others.append(f"{pid}:{(int(stat[11]) + int(stat[12])) / 100:.0f}s:{cmd[:80]}")
    rss = open("/proc/self/statm").read().split()[1]
    with open(path, "a") as f:
        f.write(f"{request.node.nodeid} wall {time.monotonic() - t0:.1f} cpu "
                f"{time.process_time() - c0:.1f} threads {threading.active_count()} rss "
                f"{int(rss) * 4096 >> 20} MiB load {os.getloadavg()[0]:.2f} others {len(others)}\n")
        for o in others:
            f.write(f"    {o}\n")


WITNESS = pytest.StashKey()


@pytest.fixture(scope="session", autouse=True)
def witness(request, tmp_path_factory):
    """A stall witness on every CPU for the whole run (support/stall_witness.py): what this VM did
    to the CPUs -- a failed test's report gets it as its 'machine' section, and the real-time
    tests print it beside their figures."""
    from support.stall_witness import StallWitness
    with StallWitness(tmp_path_factory.mktemp("stall_witness")) as w:
        request.config.stash[WITNESS] = w
        yield w


def pytest_terminal_summary(terminalreporter, config):
    """The machine over the whole run, as the witness saw it (one line at the end)."""
    w = config.stash.get(WITNESS, None)
    if w is not None:
        terminalreporter.write_line(f"this run's {w.report(w.started, time.time())}")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    w = item.config.stash.get(WITNESS, None)
    if w is not None and report.failed and call.when == "call":
        report.sections.append(("machine", w.report(call.start, call.stop)))


@pytest.fixture(scope="session")
def ros():
    """rclpy initialised once for the session (in this test process)."""
    import rclpy
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture
def probe(ros):
    """A test-side ROS node with helpers to publish, collect and wait (see support/rig_testing.py)."""
    from support.rig_testing import Probe
    # The probe is a node of this process, and some tests make it the operator whose manual
    # command the selector's dead-man wants repeated every 0.3 s. A full garbage collection of
    # what the session's earlier tests left here ran 199 ms without a break (perf sched: the
    # test process's one run of 199 ms at the moment a dead-man trip failed an edge test, no
    # scheduling delay above 20 ms): collect now and keep those objects out of later passes.
    gc.collect()
    gc.freeze()
    p = Probe()
    yield p
    p.close()
    gc.unfreeze()   # what this test and the earlier ones leave may be collected again


@pytest.fixture
def processes():
    """Node processes started by a test; all stopped (SIGINT, then harder) at its end."""
    from hyd_msgs_util.launcher import ProcessGroup
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    yield group
    group.stop_all()
