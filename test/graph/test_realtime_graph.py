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
    second; the batches carry every period's row (1000 rows a second)."""
    from rclpy.qos import QoSProfile
    s = graph.session
    counts, rows = {}, {}

    def counter(topic):
        def on(data):
            counts[topic] = counts.get(topic, 0) + 1
            if topic in (contract.SAMPLE_BATCH.name, contract.PUMP_VOLTAGE_BATCH.name):
                from hyd_msgs_util import messages
                rows[topic] = rows.get(topic, 0) + len(messages.series_from_bytes(data)[1])
        return on
    from hyd_msgs_util.recorder_node import message_class
    subs = [s.node.create_subscription(message_class(t.type_name), t.name, counter(t.name),
                                       QoSProfile(depth=1000, reliability=t.qos.reliability,
                                                  durability=t.qos.durability), raw=True)
            for t in contract.TOPICS if not t.loop]
    s._pause(1.0)
    counts.clear()
    rows.clear()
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
        assert 40.0 <= rates.get(batch, 0.0) <= 55.0, (batch, rates)
    for batch, n in rows.items():
        assert 950 <= n / dt <= 1050, (batch, n / dt)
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
