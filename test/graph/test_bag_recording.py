"""Recording with the recorder node and offline analysis with hyd_bag (issue 6), over real DDS
and real bag files read back with rosbags.

- round trip: the closed loop in lockstep recorded for over 60 s of 1 kHz samples, split into
  parts; every sample in the bag (consecutive stamps in every stamp segment), stamps monotonic;
  the tracking analysis gives the controller's own max error;
- friction: test/unit/test_friction_from_a_bag.py (the analysis needs no DDS);
- a recorder killed with SIGKILL: the closed parts are read, the lost part is named and what
  could be recovered of it is read."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from support.isolation import node_echo
from hyd_backstepping.experiments.identification_run import run_identification
from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.graph.start import start_graph
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract, diagnostics
from hyd_backstepping.experiments.bag_tracking import tracking_segments
from hyd_msgs_util.bag_summary import sample_arrays
from hyd_msgs_util.bag_reader import BagError, bag_parts, read, segments_of_stamps
from hyd_msgs_util.config_files import config_path
from hyd_msgs_util.launcher import ProcessGroup, find_executable, param_args

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))


def start_recorder(group, out: Path, **params):
    rec = group.start("hyd_msgs_util", "recorder",
                      param_args({"output_dir": str(out), **params}))
    assert rec.wait_for_output("recording", 20.0), rec.output()
    return rec


class recorder_counts:
    """Messages of `topic` each running recorder has written, by bag, from its diagnostics."""

    def __init__(self, topic: str):
        from support.rig_testing import Probe
        self.topic, self.counts, self.errors = topic, {}, {}
        self.probe = Probe("recorder_counts")
        self.probe.collect(contract.DIAGNOSTICS, DiagnosticArray, callback=self._on)

    def _on(self, msg):
        for st in msg.status:
            if st.name.startswith("recorder:"):
                v = diagnostics.values_of(st)
                where = str(Path(v["bag"]).parent)  # the bag's own path moves on with each part
                self.counts[where] = int(v.get(f"{self.topic} written", "0"))
                self.errors[where] = v.get("error", "")

    def wait(self, cond, timeout: float) -> None:
        try:
            self.probe.spin_until(lambda: cond(self.counts), timeout,
                                  f"recorders to write {self.topic}")
        finally:
            self.probe.close()


def the_bag(out: Path) -> Path:
    bags = sorted(p for p in out.iterdir() if p.is_dir() and not p.name.rsplit("_", 1)[-1].isdigit())
    assert len(bags) == 1, list(out.iterdir())
    return bags[0]


def test_round_trip_of_a_closed_loop_run_and_its_tracking_analysis(ros, tmp_path):
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    session = None
    try:
        rec = start_recorder(group, tmp_path, **{"split.max_duration_s": 2.5})
        start_graph(group, lockstep=True)
        session = RigSession("bag_session")
        session.wait_for_graph()
        session.wait_for_recorder([contract.SAMPLE_BATCH.name, contract.REFERENCE.name,
                                   contract.PUMP_VOLTAGE_BATCH.name, contract.GROUND_TRUTH.name])
        session.prepare_rig(LOAD_PRESSURE)
        # one trajectory twice (the analysis must keep the runs apart): 8 s of rig time in 2.5 s
        # parts (the whole test set: test_control_dds; this checks the recording)
        runs = [session.run_trajectory(TRAJ[n]) for n in ("poly-10mm-2s", "poly-10mm-2s")]
        time.sleep(1.5)   # the controller's last diagnostics of the last run
        for node in group.nodes:
            if node is not rec:
                node.stop()
        assert rec.stop() == 0      # SIGINT: the bag is closed, metadata written
    finally:
        if session is not None:
            session.close()
        group.stop_all()
    bag = the_bag(tmp_path)
    parts = bag_parts(bag)
    assert len(parts) >= 3 and all((p / "metadata.yaml").exists() for p in parts)
    data = read(bag)
    assert not data.lost
    s = sample_arrays(data)
    total = 0
    segs = segments_of_stamps(list(s.stamp))
    assert len(segs) == 3   # the samples before the first reset, then one segment per run
    for i, (a, b) in enumerate(segs):
        if i > 0:
            assert s.stamp[a] == 0   # after a reset: every sample from the first one on
        d = np.diff(s.stamp[a:b])
        # lockstep publishes consecutive stamps; a re-sent sample repeats one (d == 0)
        assert np.all((d == 1_000_000) | (d == 0)), f"gap in stamps {s.stamp[a]}..{s.stamp[b - 1]}"
        total += len(np.unique(s.stamp[a:b]))
    assert total >= 8_000, total
    # the recorder's own account: everything it received was written, nothing missing upstream
    rec_diag = [diagnostics.values_of(st) for _, m in data.messages[contract.DIAGNOSTICS.name]
                for st in m.status if st.name.startswith("recorder:")]
    assert rec_diag and rec_diag[-1]["samples_missing"] == "0"
    # tracking from the bag = the controller's own figure for each run
    ctrl = [(t, diagnostics.values_of(st)) for t, m in data.messages[contract.DIAGNOSTICS.name]
            for st in m.status if st.name.startswith("backstepping_controller:")]
    segs = tracking_segments(data)
    assert [g.name for g in segs] == [r.name for r in runs]
    for seg, run in zip(segs, runs):
        lo, hi = seg.recv_window
        own = [v for t, v in ctrl if lo <= t <= hi and v.get("run_start_ns") == str(seg.start_ns)]
        assert own, seg.name
        # the diagnostics carry 6 significant digits; where the controller had to carry a late
        # reference point forward (its diagnostics count them) its error differs by the
        # extrapolation's, well below 1 um
        assert seg.max_measured_error == pytest.approx(float(own[-1]["error_max_m"]), rel=1e-5, abs=1e-6)
        # the session's figure covers the trajectory only, the bag's segment the hold after it too
        during = seg.t <= TRAJ[seg.name].duration + 1e-9
        assert np.max(np.abs(seg.x_true - seg.x_ref)[during]) == pytest.approx(run.max_error, abs=1e-12)
        print(f"\n  {seg.line()}")


def test_a_killed_recorder_leaves_closed_parts_and_says_what_is_lost(ros, tmp_path):
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    try:
        topics = f"{contract.SAMPLE_BATCH.name},{contract.CLOCK.name},{contract.GROUND_TRUTH.name}"
        rec = start_recorder(group, tmp_path / "split", topics=topics,
                             **{"split.max_duration_s": 2.0})
        whole = start_recorder(group, tmp_path / "whole", topics=topics,
                               **{"split.max_duration_s": 0.0})
        sim = group.start("hyd_plant_sim", "simulator", param_args({"lockstep": False}))
        assert sim.wait_for_output("simulated rig up", 20.0)
        # until both have written >= 7 s of samples (by their own count, 20 per batch): a fixed
        # sleep left too little in the unsplit part for a complete chunk on a loaded CI machine
        written = recorder_counts(contract.SAMPLE_BATCH.name)
        written.wait(lambda c: len(c) == 2 and min(c.values()) >= 350, 60.0)
        for r in (rec, whole):
            r.send(signal.SIGKILL)
            r.wait(5.0)
    finally:
        group.stop_all()
    # one part of 7 s, never closed: its complete 1 MiB chunks are recovered, the rest is named
    data = read(the_bag(tmp_path / "whole"))
    assert len(data.lost) == 1 and "recovered" in data.lost[0], data.lost
    s = sample_arrays(data)
    assert len(s.stamp) > 2000 and np.all(np.diff(s.stamp) > 0)
    bag = the_bag(tmp_path / "split")
    data = read(bag)
    assert len(data.lost) == 1 and "never closed" in data.lost[0], data.lost
    s = sample_arrays(data)
    assert len(s.stamp) > 3000          # the closed parts: at least 3 x 2 s at 1 kHz (real time)
    # the CLI says the same, and exits 0 (the bag is readable up to the loss)
    exe = find_executable("hyd_msgs_util", "hyd_bag")
    out = subprocess.run([sys.executable, str(exe), "summary", str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "LOST:" in out.stdout and contract.SAMPLE.name in out.stdout


def test_a_full_disk_stops_the_recording_says_why_and_leaves_what_was_written(ros, tmp_path):
    """A size quota (RLIMIT_FSIZE: writes beyond it fail with EFBIG, as on a full disk): the
    recorder stops writing, reports the error on /diagnostics, exits 1 naming it; the bag is
    readable up to the fault and the reader says what is lost. (It records the 1 kHz sample
    topic itself, named in `topics`, as one may to look into the loop.)"""
    import resource
    quota = 1_500_000  # bytes: one complete 1 MiB chunk fits, the second does not
    out = tmp_path / "quota"
    exe = find_executable("hyd_msgs_util", "recorder")
    topics = f"{contract.SAMPLE.name},{contract.GROUND_TRUTH.name}"
    rec = subprocess.Popen(
        [str(exe), "--ros-args", *param_args({"output_dir": str(out), "topics": topics,
                                             "split.max_duration_s": 0.0})],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (quota, quota)))
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    try:
        sim = group.start("hyd_plant_sim", "simulator", param_args({"lockstep": False}))
        assert sim.wait_for_output("simulated rig up", 20.0)
        counts = recorder_counts(contract.SAMPLE.name)
        counts.wait(lambda c: any(counts.errors.values()), 60.0)
        error = next(e for e in counts.errors.values() if e)
        rec.send_signal(signal.SIGINT)
        text, _ = rec.communicate(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
        group.stop_all()
    print(f"\n  recorder: {error[:120]}")
    assert "File too large" in error or "No space" in error, error
    assert rec.returncode == 1, text
    assert "ended incomplete" in text and "Traceback" not in text, text
    data = read(the_bag(out))
    assert data.lost and "recovered" in data.lost[0], data.lost
    s = sample_arrays(data)
    assert len(s.stamp) > 1000 and np.all(np.diff(s.stamp) > 0)
    print(f"  read back: {len(s.stamp)} samples; lost: {data.lost[0][:100]}")


def test_missing_and_foreign_bags_get_a_clear_error(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        read(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    data = read(tmp_path / "empty")
    assert data.lost   # no metadata: named as lost, nothing invented
    with pytest.raises(BagError, match="no messages on"):
        data.need(contract.SAMPLE.name)
    exe = find_executable("hyd_msgs_util", "hyd_bag")
    out = subprocess.run([sys.executable, str(exe), "tracking", str(tmp_path / "nothing")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "no such bag" in out.stderr


def test_relay_identification_offline_from_the_bag_gives_the_online_result(ros, tmp_path):
    from hyd_backstepping.identification.relay_offline import relay_offline
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    session = None
    topics = ",".join(t.name for t in (contract.SAMPLE_BATCH, contract.CONTROL_COMMAND_BATCH,
                                        contract.IDENTIFICATION_PROGRESS,
                                        contract.IDENTIFICATION_RESULT))
    try:
        rec = start_recorder(group, tmp_path / "bags", topics=topics)
        start_graph(group, lockstep=True, controller="identification",
                    controller_params={"output_dir": str(tmp_path / "ident"),
                                       "positions": [0.25, 0.27]})
        session = RigSession("bag_relay_session")
        session.wait_for_nodes(["plant_sim", "selector", "relay_identification"])
        session.wait_until_the_selector_hears("relay_identification")   # before mode 1
        session.wait_for_recorder([contract.SAMPLE_BATCH.name, contract.CONTROL_COMMAND_BATCH.name,
                                   contract.IDENTIFICATION_PROGRESS.name])
        session.prepare_rig(LOAD_PRESSURE)
        online = run_identification(session, progress=lambda text: None)
        assert online["state"] == "done", online["reason"]
        time.sleep(0.5)
        assert rec.stop() == 0
    finally:
        if session is not None:
            session.close()
        group.stop_all()
    lines = relay_offline(read(the_bag(tmp_path / "bags")))
    assert len(lines) == 2, lines
    for line, p in zip(lines, online["positions"]):
        print(f"\n  {line}")
        assert "offline detector" not in line, line
        t_off = float(line.split("T_crit")[1].split("ms")[0])
        a_off = float(line.split("A_osc")[1].split("um")[0])
        assert t_off == pytest.approx(p["t_crit_s"] * 1e3, abs=1e-3)   # printed to 1 us
        assert a_off == pytest.approx(p["a_osc_m"] * 1e6, abs=0.01)    # printed to 0.01 um


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("version", [8, 9])
def test_reads_bags_of_both_versions_and_storages(tmp_path, storage, version):
    """Bags laid out as `ros2 bag record` writes them (rosbags' Writer, the Jazzy types): the
    analysis reads versions 8 and 9, mcap and sqlite3, alike."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from hyd_msgs_util.bag_summary import summary
    from hyd_msgs_util.bag_writer import typestore
    ts = typestore()
    js, hdr, tm = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                          "builtin_interfaces/msg/Time"))
    path = tmp_path / "native"
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=version, storage_plugin=plugin) as w:
        conn = w.add_connection(contract.SAMPLE.name, "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(1500):
            m = js(header=hdr(stamp=tm(sec=0, nanosec=k * 1_000_000), frame_id=""),
                   name=["x_c", "p_A", "p_B", "p_L", "alpha", "end_left", "end_right", "x_raw"],
                   position=np.array([0.25 + k * 1e-6, 5e6, 2e5, 5e6, 0.0, 0.0, 0.0, 0.37]),
                   velocity=np.empty(0), effort=np.empty(0))
            w.write(conn, 10_000 + k * 1_000_000, ts.serialize_cdr(m, js.__msgtype__))
    data = read(path)
    s = sample_arrays(data)
    assert len(s.stamp) == 1500 and np.all(np.diff(s.stamp) == 1_000_000)
    assert s.x[-1] == pytest.approx(0.25 + 1499e-6)
    assert any("1500 in 1 stamp segment" in line and "0 gaps" in line for line in summary(data))


def test_bags_of_the_per_sample_contract_still_read(tmp_path):
    """A bag recorded before the batches (every topic a JointState per sample: the sample, the
    reference x_d..j_d, the ground truth, the actuator command): summary and tracking read it as
    they did. The true position here is the reference plus a known 7 um."""
    from rosbags.rosbag2 import Writer
    from hyd_msgs_util.bag_summary import summary
    from hyd_msgs_util.bag_writer import typestore
    ts = typestore()
    js, hdr, tm, st = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                              "builtin_interfaces/msg/Time", "std_msgs/msg/String"))
    path = tmp_path / "old"
    start, n = 5_000_000_000, 2000

    def joint(k, names, values):
        return ts.serialize_cdr(js(header=hdr(stamp=tm(sec=(start + k * 1_000_000) // 10**9,
                                                    nanosec=(start + k * 1_000_000) % 10**9),
                                              frame_id=""),
                                   name=names, position=np.array(values), velocity=np.empty(0),
                                   effort=np.empty(0)), js.__msgtype__)
    with Writer(path, version=8) as w:
        c = {t: w.add_connection(t, "sensor_msgs/msg/JointState", typestore=ts)
             for t in (contract.SAMPLE.name, contract.REFERENCE.name, contract.GROUND_TRUTH.name,
                       contract.PUMP_VOLTAGE.name)}
        status = w.add_connection(contract.REFERENCE_STATUS.name, "std_msgs/msg/String", typestore=ts)
        w.write(status, 1, ts.serialize_cdr(st(data=f"poly-10mm-2s:running:{start}"), st.__msgtype__))
        for k in range(n):
            t = 10 + k * 1_000_000
            x_d = 0.245 + 1e-6 * k
            w.write(c[contract.REFERENCE.name], t, joint(k, ["x_d", "v_d", "a_d", "j_d"], [x_d, 1e-3, 0, 0]))
            w.write(c[contract.SAMPLE.name], t + 1, joint(k, ["x_c", "p_A", "p_B", "p_L", "alpha",
                                                            "end_left", "end_right", "x_raw"],
                                                        [x_d + 20e-6, 5e6, 2e5, 5e6, 0, 0, 0, 0.37]))
            w.write(c[contract.GROUND_TRUTH.name], t + 2,
                    joint(k, ["x", "v", "p_A", "p_B", "p_L", "alpha", "alpha_dot"],
                          [x_d + 7e-6, 1e-3, 5e6, 2e5, 5e6, 0, 0]))
            w.write(c[contract.PUMP_VOLTAGE.name], t + 3, joint(k, ["u_pump"], [2.5]))
    data = read(path)
    assert any(f"{n} in 1 stamp segment" in line and "0 gaps" in line for line in summary(data))
    (seg,) = tracking_segments(data)
    assert seg.name == "poly-10mm-2s" and len(seg.t) == n and seg.missing == 0
    assert seg.max_error == pytest.approx(7e-6, abs=1e-12)   # true position - reference
    assert seg.max_measured_error == pytest.approx(20e-6, abs=1e-12)
    assert np.all(seg.u == 2.5)
