"""The real-time graph over real DDS: the per-period budget (only the loop at 1 kHz, everything
else in 50 Hz batches; the reference node and the recorder read no loop topic) and the scheduling
(the loop's processes at SCHED_FIFO on one core with locked memory once up, the observers not).
A node the OS refuses: test_realtime.py."""
import os
import time

import pytest

from support.fault_graph import running_graph
from hyd_backstepping.graph.spec import graph_nodes
from hyd_msgs_util import contract
from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.realtime import cpus_of, locked_bytes, scheduling_of, spins, thread_ids, thread_name

RT = read_parameter_file(config_path("realtime.yaml"), "any")
LOOP = {"simulator": "plant_sim", "selector": "selector", "controller": "backstepping_controller"}
OBSERVERS = {"recorder": "recorder", "reference": "reference"}


@pytest.fixture(scope="module")
def graph(ros, tmp_path_factory):
    rec = {"output_dir": str(tmp_path_factory.mktemp("bags")), "prefix": "budget"}
    with running_graph(graph_nodes(lockstep=False, recorder_params=rec), "budget_session") as g:
        g.session._pause(1.0)   # the loop's nodes raise themselves 0.5 s after they are up
        yield g


def _subscribers(node, topic):
    return sorted(i.node_name for i in node.get_subscriptions_info_by_topic(topic))


def test_only_the_loop_reads_the_loop_topics(graph):
    n = graph.session.node
    assert _subscribers(n, contract.SAMPLE.name) == ["backstepping_controller", "selector"]
    assert _subscribers(n, contract.CONTROL_COMMAND.name) == ["selector"]
    assert _subscribers(n, contract.PUMP_VOLTAGE.name) == ["plant_sim"]
    # the reference node times itself by the sample batches; the recorder records batches
    assert "reference" in _subscribers(n, contract.SAMPLE_BATCH.name)
    assert "recorder" in _subscribers(n, contract.SAMPLE_BATCH.name)
    for t in contract.TOPICS:
        if t.loop:
            assert "recorder" not in _subscribers(n, t.name), t.name
            assert "reference" not in _subscribers(n, t.name), t.name


def test_everything_but_the_loop_travels_at_50_hz_or_less(graph):
    """Counted over 3 s at a subscriber of every non-loop topic: no topic above 55 messages a
    second, the batches among them; and the batches carry every period's row: the rows of the
    sample batches between two of the simulator's reports are its steps between them, those of
    the actuator command batches the selector's commands (its own counts, on /diagnostics). Not
    rows per second of wall time: a loop a busy machine slowed (seen in CI: the controller answered
    90 % of the samples for 3 s) publishes fewer rows, and every one of them is in a batch."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile
    from hyd_msgs_util import diagnostics, messages
    from hyd_msgs_util.recorder_node import message_class
    s = graph.session
    counts, rows = {}, {}
    # per node that counts what it batches: (its counter's value, rows received by then) per report
    batched = {contract.SAMPLE_BATCH.name: ("plant_sim", "steps"),
               contract.PUMP_VOLTAGE_BATCH.name: ("selector", "commands")}
    marks = {b: [] for b in batched}

    def counter(topic):
        def on(data):
            counts[topic] = counts.get(topic, 0) + 1
            if topic in batched:
                rows[topic] = rows.get(topic, 0) + len(messages.series_from_bytes(data)[1])
        return on

    def on_diag(msg):
        for st in msg.status:
            v = diagnostics.values_of(st)
            for batch, (node, key) in batched.items():
                if st.name.startswith(node) and key in v:
                    marks[batch].append((int(v[key]), rows.get(batch, 0)))
    subs = [s.node.create_subscription(message_class(t.type_name), t.name, counter(t.name),
                                       QoSProfile(depth=1000, reliability=t.qos.reliability,
                                                  durability=t.qos.durability), raw=True)
            for t in contract.TOPICS if not t.loop]
    subs.append(s.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, on_diag,
                                           QoSProfile(depth=100)))
    s._pause(1.0)
    counts.clear()
    t0 = time.monotonic()
    s._pause(3.0)
    dt = time.monotonic() - t0
    for sub in subs:
        s.node.destroy_subscription(sub)
    rates = {t: c / dt for t, c in counts.items()}
    print("\n  " + ", ".join(f"{t} {r:.0f}/s" for t, r in sorted(rates.items())))
    assert all(r <= 55.0 for r in rates.values()), rates
    for batch in (contract.SAMPLE_BATCH.name, contract.PUMP_VOLTAGE_BATCH.name,
                  contract.GROUND_TRUTH.name, contract.REFERENCE.name):
        assert rates.get(batch, 0.0) > 0.0, (batch, rates)
    for batch, m in marks.items():
        assert len(m) >= 3, (batch, m)   # 1 Hz reports over 4 s
        (c0, r0), (c1, r1) = m[0], m[-1]
        published, received = c1 - c0, r1 - r0
        print(f"  {batch}: {received} rows for {published} published ({published / (len(m) - 1):.0f}/s)")
        assert published > 500, (batch, m)
        # at each report up to a batch's rows are not yet flushed, and a batch may be on the way:
        # the two ends' lags differ by at most 2 batches (a lost batch is 20 rows)
        assert abs(received - published) <= 2 * 20, (batch, m)
    assert graph.session.safety.get("stopped") == "False", graph.session.safety


def test_the_loop_runs_at_fifo_on_one_core_and_the_observers_do_not(graph):
    everything = sorted(os.sched_getaffinity(0))
    cores = {}
    for exe, node in LOOP.items():
        # config/realtime.yaml: the rig's side on a core, the control chain on another
        cpu = cpus_of(read_parameter_file(config_path("realtime.yaml"), node)["realtime.cpu_affinity"])
        cores[exe] = cpu
        proc = graph.node(exe)
        pid = proc.proc.pid
        tids = [t for t in thread_ids(pid) if not spins(t, pid)]
        assert tids and all(scheduling_of(t) == (os.SCHED_FIFO, RT["realtime.thread_priority"])
                            for t in tids), (exe, [scheduling_of(t) for t in tids])
        assert all(sorted(os.sched_getaffinity(t)) == cpu for t in tids), exe
        # Fast DDS's asynchronous writer thread busy-waits: normal priority, any CPU (realtime.py)
        spinning = [t for t in thread_ids(pid) if spins(t, pid)]
        assert [thread_name(t, pid) for t in spinning] == ["dds.asyn.0.0"], exe
        assert all(scheduling_of(t) == (os.SCHED_OTHER, 0)
                   and sorted(os.sched_getaffinity(t)) == everything for t in spinning), exe
        assert locked_bytes(proc.proc.pid) > 10 << 20, exe
        assert proc.output().count("real time: on CPU") == 1, proc.output()[-2000:]
    assert cores["selector"] == cores["controller"]
    assert len(everything) == 1 or cores["simulator"] != cores["controller"]
    for exe in OBSERVERS:
        proc = graph.node(exe)
        tids = thread_ids(proc.proc.pid)
        assert all(scheduling_of(t) == (os.SCHED_OTHER, 0) for t in tids), exe
        assert sorted(os.sched_getaffinity(proc.proc.pid)) == everything, exe
        assert locked_bytes(proc.proc.pid) == 0, exe


def _shared_memory_segments(pid: int) -> list[str]:
    """Fast DDS's shared-memory segments mapped by process `pid` (/proc/<pid>/maps)."""
    with open(f"/proc/{pid}/maps") as f:
        return sorted({line.split()[-1] for line in f if "/dev/shm/fastrtps" in line})


def test_the_graph_talks_over_the_loopback_and_maps_no_shared_memory(graph):
    """config/fastdds_localhost.xml: on one machine every node of the graph is a UDP-only
    participant on 127.0.0.1 -- opening a joining reader's shared-memory port stalled the loop
    333 ms (why, in the file). This test process is a stock LOCALHOST participant (shared memory
    and UDP), and it hears the graph and is heard by it: the topics above reach it, and the
    selector, which answers its reset and mode requests, runs."""
    for exe in (*LOOP, *OBSERVERS):
        proc = graph.node(exe)
        assert _shared_memory_segments(proc.proc.pid) == [], (exe, _shared_memory_segments(proc.proc.pid))
        env = open(f"/proc/{proc.proc.pid}/environ").read().split("\0")
        assert "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in env, exe   # what it was started with
    # the test process itself: rmw's own LOCALHOST set-up, shared memory among its transports
    assert _shared_memory_segments(os.getpid()), "the test process maps no shared memory"
    assert not graph.stopped() and graph.session.safety.get("mode") == "1", graph.session.safety
