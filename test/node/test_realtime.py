"""Real-time scheduling of the loop's processes (realtime.py), in processes of their own: raised
where the OS allows it, refused with the reason -- and running on -- where it does not (a probe
process, and a real selector node over DDS, alone in its domain)."""
import json
import os
import shutil
import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from hyd_msgs_util import contract
from hyd_msgs_util.launcher import find_executable
from hyd_msgs_util.realtime import scheduling_of, spins, thread_ids

PROBE = r"""
import ctypes, json, os, sys, threading, time
from hyd_msgs_util.realtime import raise_to_realtime, scheduling_of, thread_ids, locked_bytes
from hyd_msgs_util.realtime import spins, thread_name
before = threading.Thread(target=time.sleep, args=(1.0,)); before.start()
def spinner():   # named as Fast DDS names its asynchronous writer thread (prctl PR_SET_NAME)
    ctypes.CDLL(None).prctl(15, b"dds.asyn.0.0"); time.sleep(1.0)
threading.Thread(target=spinner).start(); time.sleep(0.1)
r = raise_to_realtime(int(sys.argv[1]), sys.argv[2] == "1", [int(c) for c in sys.argv[3:]])
after = threading.Thread(target=time.sleep, args=(1.0,)); after.start()   # started later: inherits
print(json.dumps({"done": r.done, "refused": r.refused, "text": r.text(),
                  "threads": [scheduling_of(t) for t in thread_ids() if not spins(t)],
                  "affinity": [sorted(os.sched_getaffinity(t)) for t in thread_ids() if not spins(t)],
                  "spinning": [[thread_name(t), scheduling_of(t), sorted(os.sched_getaffinity(t))]
                               for t in thread_ids() if spins(t)],
                  "locked": locked_bytes()}))
"""


def _probe(*args, prefix=()):
    out = subprocess.run([*prefix, sys.executable, "-c", PROBE, *map(str, args)],
                         capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _privileged() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


@pytest.mark.skipif(not _privileged(), reason="this machine grants no SCHED_FIFO to the tests "
                    "(not root, no rtprio limit): the refusal test below covers that case")
def test_raised_all_threads_pinned_and_locked():
    last = sorted(os.sched_getaffinity(0))[-1]
    r = _probe(12, 1, -1)
    assert not r["refused"], r["text"]
    assert len(r["threads"]) == 3
    assert all(t == [os.SCHED_FIFO, 12] for t in r["threads"])       # also the thread started later
    assert all(a == [last] for a in r["affinity"])
    # the busy-waiting middleware thread: normal priority, any CPU (realtime.SPINNING_THREADS)
    assert r["spinning"] == [["dds.asyn.0.0", [os.SCHED_OTHER, 0], sorted(os.sched_getaffinity(0))]]
    assert r["locked"] > 10 << 20
    assert f"on CPU {last}" in r["text"] and "SCHED_FIFO priority 12 (2 threads; dds.asyn.0.0 at " \
        "the normal priority)" in r["text"], r["text"]


def test_refused_by_the_os_says_why_and_runs_on():
    if shutil.which("setpriv") is None or shutil.which("prlimit") is None:
        pytest.fail("setpriv and prlimit (util-linux) are needed to take the rights away")
    # no CAP_SYS_NICE / CAP_IPC_LOCK, rtprio limit 0, memlock 64 KiB: as on a PC without rtprio
    r = _probe(12, 1, prefix=("prlimit", "--rtprio=0", "--memlock=65536:65536", "setpriv",
                               "--bounding-set=-sys_nice,-ipc_lock"))
    assert all(t == [os.SCHED_OTHER, 0] for t in r["threads"])
    assert r["locked"] == 0
    text = " ".join(r["refused"])
    assert "SCHED_FIFO priority 12: Operation not permitted" in text and "rtprio limit 0" in text
    assert "mlockall" in text and "memlock limit 65536 bytes" in text


@pytest.mark.skipif(not _privileged(), reason="needs SCHED_FIFO (root or an rtprio limit)")
def test_unknown_cpu_is_refused_and_the_rest_still_applies():
    r = _probe(12, 0, 4096)
    assert r["refused"] == ["CPU affinity [4096]: CPU 4096 is not among the usable CPUs "
                            f"{sorted(os.sched_getaffinity(0))}"]
    assert all(t == [os.SCHED_FIFO, 12] for t in r["threads"])
    assert all(a == sorted(os.sched_getaffinity(0)) for a in r["affinity"])


def test_priority_0_leaves_scheduling_and_cpus_to_the_os():
    r = _probe(0, 0, -1)     # (lockstep graphs: no real time to keep)
    assert not r["refused"] and not r["done"]
    assert all(t == [os.SCHED_OTHER, 0] for t in r["threads"])
    assert all(a == sorted(os.sched_getaffinity(0)) for a in r["affinity"])


def test_a_loop_node_the_os_refuses_says_so_once_and_runs_on(probe, tmp_path):
    if shutil.which("setpriv") is None or shutil.which("prlimit") is None:
        pytest.fail("setpriv and prlimit (util-linux) are needed to take the rights away")
    exe = find_executable("hyd_io_bridge", "selector")
    log = tmp_path / "selector.log"
    # no CAP_SYS_NICE / CAP_IPC_LOCK, rtprio limit 0, memlock 64 KiB: a PC without real-time rights
    with open(log, "w") as out:
        proc = subprocess.Popen(["prlimit", "--rtprio=0", "--memlock=65536:65536", "setpriv",
                                 "--bounding-set=-sys_nice,-ipc_lock", str(exe)],
                                stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
        probe.spin_until(lambda: state and "refused by the OS" in log.read_text(), 30.0,
                         "the selector up and its refusal in the log")
        probe.spin_for(2.0)
        text = log.read_text()
        assert text.count("real-time scheduling refused by the OS") == 1, text
        assert "SCHED_FIFO priority 50: Operation not permitted" in text and "mlockall" in text
        assert proc.poll() is None   # runs on
        assert all(scheduling_of(t) == (os.SCHED_OTHER, 0) for t in thread_ids(proc.pid))
    finally:
        proc.send_signal(2)
        assert proc.wait(10) == 0


def test_a_loop_node_paced_by_a_lockstep_simulator_stays_at_the_normal_priority(processes, probe):
    """config/realtime.yaml asks for SCHED_FIFO 50; a selector on use_sim_time has no real time
    to keep and stays at the normal priority on every CPU, its memory unlocked."""
    from hyd_msgs_util.launcher import param_args
    from hyd_msgs_util.realtime import locked_bytes
    sel = processes.start("hyd_io_bridge", "selector", param_args({"use_sim_time": True}))
    probe.spin_until(lambda: "lockstep: normal scheduling" in sel.output(), 30.0,
                     "the selector up and its scheduling in the log")
    probe.spin_for(0.5)
    assert sel.output().count("lockstep: normal scheduling") == 1, sel.output()
    assert "real time:" not in sel.output() and "refused" not in sel.output()
    tids = thread_ids(sel.proc.pid)
    assert tids and all(scheduling_of(t) == (os.SCHED_OTHER, 0) for t in tids)
    assert all(sorted(os.sched_getaffinity(t)) == sorted(os.sched_getaffinity(0)) for t in tids)
    assert locked_bytes(sel.proc.pid) == 0


def test_a_loop_node_in_a_lockstep_paced_to_real_time_keeps_its_real_time_scheduling(processes, probe):
    """The same selector on use_sim_time with realtime.paced_lockstep (the launchers' --paced):
    raised to config/realtime.yaml's SCHED_FIFO 50 on its CPU, as in real time."""
    from hyd_msgs_util.launcher import param_args
    sel = processes.start("hyd_io_bridge", "selector",
                          param_args({"use_sim_time": True, "realtime.paced_lockstep": True}))
    probe.spin_until(lambda: "real time:" in sel.output(), 30.0,
                     "the selector up and its scheduling in the log")
    assert "lockstep: normal scheduling" not in sel.output()
    tids = [t for t in thread_ids(sel.proc.pid) if not spins(t, sel.proc.pid)]
    assert tids and all(scheduling_of(t) == (os.SCHED_FIFO, 50) for t in tids)


def test_a_loop_node_reports_its_scheduling_on_diagnostics(processes, probe):
    """The selector's /diagnostics carry what raising it did (the text its log gives), the value
    a session waits for before it selects a mode (RigSession.wait_for_graph); a process that
    asks for no real-time scheduling reports none, one not yet raised reports PENDING."""
    from diagnostic_msgs.msg import DiagnosticArray
    from hyd_msgs_util import diagnostics, realtime
    assert realtime.diagnostic_values() == {}   # this process (the test) asks for none
    sel = processes.start("hyd_io_bridge", "selector")
    reports = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)

    def scheduling():
        for msg in reversed(reports):
            for st in msg.status:
                if st.name.startswith("selector:"):
                    return diagnostics.values_of(st).get("realtime")
    probe.spin_until(lambda: scheduling() not in (None, realtime.PENDING), 30.0,
                     "the selector's scheduling on /diagnostics")
    logged = next(line for line in sel.output().splitlines() if "real time:" in line)
    assert logged.endswith("real time: " + scheduling()), (logged, scheduling())
    realtime.set_process_state(realtime.PENDING)
    try:
        assert realtime.diagnostic_values() == {"realtime": realtime.PENDING}
    finally:
        realtime._process_state = None


def test_priority_out_of_range_is_a_programming_error():
    from hyd_msgs_util.realtime import raise_to_realtime
    with pytest.raises(ValueError):
        raise_to_realtime(100, False)
