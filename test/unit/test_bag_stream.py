"""The one-pass bag reader (bag_reader.BagStream, read) and its numpy rows (bag_rows), against
the per-message decoding they replace: rosbags' own deserialisation of every message and
sample.sample_from_channels per row. Bags written with rosbags (SplitBagWriter); no ROS node."""
import math
import random
import shutil

import numpy as np
import pytest

from hyd_msgs_util import cdr, contract, messages
from hyd_msgs_util.bag_reader import BagError, BagStream, read, segments_of_stamps
from hyd_msgs_util.bag_rows import REFERENCE_POINTS, TRAJECTORY, RowsBuilder
from hyd_msgs_util.bag_summary import sample_arrays, stamp_gaps, summary
from hyd_msgs_util.bag_writer import OPEN_MARKER, SplitBagWriter, typestore
from hyd_msgs_util.sample import SAMPLE_CHANNELS, SampleError, sample_from_channels

MS = 1_000_000
T0 = 1_700_000_000_000_000_000   # receive times since 1970 [ns]: beyond a float's 53 bits
TRAJ = "trajectory_msgs/msg/JointTrajectory"
GOOD = [0.25, 5e6, 2e5, 5e6, 0.0, 0.0, 1.0, 0.37]
TS = typestore()


def _per_point(data: bytes, reference: bool):
    """Rows of a JointTrajectory the slow way: rosbags' deserialisation, point by point."""
    m = TS.deserialize_cdr(data, TRAJ)
    t0 = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    out = []
    for p in m.points:
        st = t0 + p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
        if reference:
            if len(p.positions) and len(p.velocities) and len(p.accelerations):
                out.append((st, (p.positions[0], p.velocities[0], p.accelerations[0])))
        else:
            out.append((st, tuple(float(v) for v in p.positions)))
    return out


def _rows_of(rows):
    return [(int(s), tuple(v[:w])) for s, v, w in zip(rows.stamp, rows.values.tolist(), rows.width)]


@pytest.mark.parametrize("reference", [False, True])
def test_trajectory_rows_equal_rosbags_point_by_point(reference):
    rng = random.Random(3)
    together, want_all = RowsBuilder(REFERENCE_POINTS if reference else TRAJECTORY), []
    together.DECODE_EVERY = 37        # decoded in several goes
    for i in range(300):
        n_points, width = rng.randint(0, 25), rng.randint(0, 9)
        shape = [rng.choice([width, width, rng.randint(0, 3)]) for _ in range(4)]
        ragged = rng.random() < 0.2
        pts = []
        for k in range(n_points):
            lens = [rng.randint(0, 3) for _ in range(4)] if ragged else shape
            seqs = [tuple(rng.uniform(-1e6, 1e6) for _ in range(n)) for n in lens]
            pts.append(cdr.TrajectoryPoint(k * MS + rng.randint(0, 999), *seqs))
        names = [f"{rng.choice('cd')}{i}" for i in range(width)]   # alike but for a name
        data = cdr.encode_joint_trajectory(rng.randint(0, 2**40), names, pts,
                                           rng.choice(["", "a", "abcde"]))
        b = RowsBuilder(REFERENCE_POINTS if reference else TRAJECTORY)
        b.add(T0, data)
        rows = b.finish()
        want = _per_point(data, reference)
        assert _rows_of(rows) == want
        assert np.all(rows.recv == T0)
        for k in range(rng.choice([1, 1, 5])):      # several alike in a row
            together.add(T0 + i, data)
            want_all += [(T0 + i, names, row) for row in want]
    # all of them decoded together (bag_batches: the messages of one length at once), in order
    rows = together.finish()
    got = [(int(t), rows.channel_sets[k], row)
           for t, k, row in zip(rows.recv, rows.names, _rows_of(rows))]
    assert [(t, r) for t, _, r in got] == [(t, r) for t, _, r in want_all]
    if not reference:
        assert [n for _, n, _ in got] == [tuple(n) for _, n, _ in want_all]


def test_a_truncated_batch_is_an_error_not_rows():
    data = messages.series_bytes(SAMPLE_CHANNELS, [(k * MS, GOOD) for k in range(20)])
    b = RowsBuilder(TRAJECTORY)
    with pytest.raises(cdr.CdrError):
        b.add(T0, data[:-30])
        b.finish()


def test_sample_arrays_take_and_refuse_what_sample_from_channels_does(tmp_path):
    rng = random.Random(5)
    names = list(SAMPLE_CHANNELS)
    cases = []
    for k in range(600):
        n, v = list(names), list(GOOD)
        kind = rng.randrange(9)
        if kind == 1:
            v[rng.randrange(8)] = rng.choice([math.nan, math.inf, 1e12, -2e5])
        elif kind == 2:
            v[rng.choice([5, 6])] = 0.5                        # an end switch neither 0 nor 1
        elif kind == 3:
            del n[2], v[2]                                      # no p_B sensor: valid
        elif kind == 4:
            del n[0], v[0]                                      # no x_c
        elif kind == 5:
            n[3] = "bogus"
        elif kind == 6:
            n[1] = "x_c"                                        # repeated
        elif kind == 7:
            v = v[:-1]                                          # length mismatch
        cases.append((k * MS, n, v))
    w = SplitBagWriter(tmp_path, "b", {contract.SAMPLE.name: "sensor_msgs/msg/JointState"})
    for k, (st, n, v) in enumerate(cases):
        w.write(contract.SAMPLE.name, T0 + k * MS, _joint_state(st, n, v))
    w.close()
    s = sample_arrays(read(tmp_path / "b"))
    ok = []
    for st, n, v in cases:
        try:
            ok.append(sample_from_channels(st, n, v))
        except SampleError:
            pass
    assert s.bad == len(cases) - len(ok)
    assert s.stamp.tolist() == [m.stamp_ns for m in ok]
    assert s.x.tolist() == [m.x for m in ok]
    assert np.array_equal(s.p_b, [math.nan if m.p_b is None else m.p_b for m in ok], equal_nan=True)


def _joint_state(stamp, names, values):
    ts = TS
    js, hdr, tm = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                          "builtin_interfaces/msg/Time"))
    sec, nsec = divmod(stamp, 10**9)
    return ts.serialize_cdr(js(header=hdr(stamp=tm(sec=sec, nanosec=nsec), frame_id=""),
                               name=list(names), position=np.array(values, float),
                               velocity=np.empty(0), effort=np.empty(0)), js.__msgtype__)


def _recorded(tmp_path, seconds=6.0, split=2.0):
    """A recorder-like bag: sample and pump batches, a status topic, split in parts; with a
    reset (stamps back to 0) half way and one re-sent sample and one gap."""
    topics = {contract.SAMPLE_BATCH.name: TRAJ, contract.PUMP_VOLTAGE_BATCH.name: TRAJ,
              contract.REFERENCE_STATUS.name: "std_msgs/msg/String"}
    w = SplitBagWriter(tmp_path, "rec", topics, max_duration_s=split)
    ts = TS
    st = ts.types["std_msgs/msg/String"]
    n = int(seconds * 1000)
    first = [k * MS for k in range(n // 2)]
    first.insert(100, first[99])              # re-sent
    del first[300:303]                        # a gap of 3
    reset = len(first)
    stamps = first + [k * MS for k in range(n - n // 2)]
    batches = [(i, stamps[i:min(i + 20, reset)]) for i in range(0, reset, 20)]
    batches += [(i, stamps[i:i + 20]) for i in range(reset, len(stamps), 20)]
    for i, chunk in batches:   # a batch holds one clock's rows (batching.Batcher)
        t = T0 + (i + 20) * MS
        rows = [(s, [0.25 + s * 1e-12] + GOOD[1:]) for s in chunk]
        w.write(contract.SAMPLE_BATCH.name, t, messages.series_bytes(SAMPLE_CHANNELS, rows))
        w.write(contract.PUMP_VOLTAGE_BATCH.name, t + 1,
                messages.series_bytes(("u_pump",), [(s, [1.5]) for s, _ in rows]))
        if i % 1000 == 0:
            w.write(contract.REFERENCE_STATUS.name, t + 2,
                    ts.serialize_cdr(st(data=f"x:running:{i}"), st.__msgtype__))
    w.close()
    return tmp_path / "rec", stamps, reset


def test_one_pass_over_split_parts_in_time_order_and_the_summary(tmp_path):
    bag, stamps, reset = _recorded(tmp_path)
    stream = BagStream(bag)
    got = list(stream)
    assert len(stream.parts) >= 3 and not stream.lost
    times = [m[2] for m in got]
    assert times == sorted(times)
    data = read(bag, keep=False)
    assert contract.REFERENCE_STATUS.name not in data.decoded     # counted only
    s = sample_arrays(data)
    assert s.stamp.tolist() == stamps and s.bad == 0
    assert data.count(contract.SAMPLE_BATCH.name) == (math.ceil(reset / 20)
                                                      + math.ceil((len(stamps) - reset) / 20))
    assert data.count(contract.PUMP_VOLTAGE.name) == len(stamps)
    lines = summary(data)
    assert any(f"samples: {len(stamps)} in 2 stamp segment(s)" in line
               and "1 gaps leaving out 3 samples; 1 re-sent; 0 malformed" in line for line in lines)
    kept = read(bag, [contract.SAMPLE.name, contract.REFERENCE_STATUS.name])
    status = kept.decoded_of(contract.REFERENCE_STATUS.name)
    assert [m.data for _, m in status][:1] == ["x:running:0"]
    assert contract.PUMP_VOLTAGE.name not in kept.rows
    # the per-message view of before: the same rows as BatchRow objects
    first = kept.messages[contract.SAMPLE.name][0][1]
    assert (first.name, first.position) == (SAMPLE_CHANNELS, tuple([0.25] + GOOD[1:]))


def test_a_never_closed_part_is_recovered_merged_and_named(tmp_path):
    bag, stamps, _ = _recorded(tmp_path, seconds=50.0, split=25.0)   # 130 kB/s: 1 MiB chunks
    parts = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert len(parts) == 2
    # the last part as a killed recorder leaves it: no metadata, the file cut inside a chunk
    last = parts[-1]
    (last / "metadata.yaml").unlink()
    (tmp_path / f"{last.name}{OPEN_MARKER}").write_text("opened_ns: 5000000000\n")
    mcap = next(last.glob("*.mcap"))
    blob = mcap.read_bytes()
    mcap.write_bytes(blob[:len(blob) * 2 // 3])
    data = read(bag)
    assert len(data.lost) == 1 and data.lost[0].startswith(f"{last.name}: never closed (opened at "
                                                           f"5.000 s); recovered"), data.lost
    s = sample_arrays(data)
    n = len(s.stamp)
    assert len(stamps) * 2 // 3 < n < len(stamps)           # the closed part and more
    assert s.stamp.tolist() == stamps[:n] and np.all(np.diff(s.recv) >= 0)
    for p in parts:
        shutil.rmtree(p)
    bag.mkdir()
    data = read(bag)
    assert data.lost and "nothing recoverable" in data.lost[0]
    with pytest.raises(BagError, match="no messages on /hyd/sample"):
        sample_arrays(data)


def test_clear_errors(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        read(tmp_path / "none")
    bag, _, _ = _recorded(tmp_path, seconds=1.0, split=0.0)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9\n")
    with pytest.raises(BagError, match="unreadable bag"):
        read(bag)


def test_segments_and_gaps_as_the_per_sample_loop():
    rng = random.Random(7)
    for _ in range(200):
        stamps, t = [], rng.randint(0, 50) * MS
        for _ in range(rng.randint(0, 60)):
            t += rng.choice([MS, MS, MS, 0, 2 * MS, 4 * MS, -30 * MS, MS // 3])
            stamps.append(t)
        ref, a = [], 0
        for i in range(1, len(stamps)):
            d = stamps[i] - stamps[i - 1]
            if d < 0 or d % MS:
                ref.append((a, i))
                a = i
        if stamps:
            ref.append((a, len(stamps)))
        assert segments_of_stamps(stamps, MS) == ref
        gaps = missing = repeats = 0
        for a, b in ref:
            d = np.diff(np.array(stamps[a:b], dtype=np.int64))
            gaps += int(np.sum(d > MS))
            missing += int(np.sum(d[d > MS] // MS - 1))
            repeats += int(np.sum(d == 0))
        got = stamp_gaps(np.array(stamps, dtype=np.int64), MS)
        assert got == (len(ref), gaps, missing, repeats)
