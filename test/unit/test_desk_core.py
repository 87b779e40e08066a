"""The control desk's ROS-free core: plot window and decimation, the jog dead-man, access rules,
the page's requests, the tuning table (issue 14)."""
import json
import math
import tracemalloc

import numpy as np
import pytest

from hyd_io_bridge.desk import access
from hyd_io_bridge.desk.dead_man import DeadMan
from hyd_io_bridge.desk.param_table import parameter_rows, unit_of, value_for_set
from hyd_io_bridge.desk.plot_window import (JSON_DECIMALS, PlotWindow, SAMPLE_FIELDS, bucket_min_max,
                                            bucket_times, window_csv)
from hyd_io_bridge.desk.requests import RequestError, parse

MS = 1_000_000


def feed(w: PlotWindow, t0_ms: int, n: int, x=lambda t: 0.25 + 0.002 * np.sin(t)) -> None:
    stamps = [(t0_ms + i) * MS for i in range(n)]
    ts = np.array(stamps) * 1e-9
    rows = np.column_stack([x(ts), np.full(n, 60e5), np.full(n, 3e5), np.full(n, 50e5),
                            np.full(n, 1e-3), np.zeros(n), np.zeros(n)])
    w.add_reference(stamps, 0.25 + 0.002 * np.sin(ts) + 20e-6)   # e = -20 um throughout
    w.add_samples(stamps, rows)
    w.add_command(stamps, np.full(n, 1.5))


def test_buckets_keep_every_extreme_in_time_order_on_one_axis():
    rng = np.random.default_rng(1)
    t = np.arange(10_000) * MS
    y = rng.normal(size=10_000)
    y[1234], y[8765] = 50.0, -50.0
    y[5000:5100] = np.nan                       # a gap
    v = bucket_min_max(t, y, 0, 10_000 * MS / 400, 400)
    assert len(v) == 800 and len(bucket_times(0, 25 * MS, 400)) == 800
    assert 50.0 in v and -50.0 in v
    k = 1234 // 25                              # bucket of the peak: (first, second) in order
    assert v[2 * k + 1] == 50.0 or v[2 * k] == 50.0
    assert np.isnan(v[2 * (5025 // 25)])        # a bucket with no finite value is empty
    w = bucket_min_max(np.array([0, 1]) * MS, np.array([3.0, 1.0]), 0, 10 * MS, 4)
    assert w[0] == 3.0 and w[1] == 1.0 and np.isnan(w[2:]).all()   # max came first


def test_frame_holds_the_window_the_error_and_the_run_max():
    w = PlotWindow(buckets=200)
    w.set_window(5.0)
    w.run.reset("sine")
    w.tracking = True
    feed(w, 0, 20_000)
    f = w.frame()
    assert len(f["t"]) == 400 and all(len(v) == 400 for v in f["traces"].values())
    dt = 5.0 / 200     # the buckets lie on a grid of the sample clock; the last holds the newest
    assert abs(f["t"][0] - (19.999 - 5.0)) < dt and 19.999 - dt < f["t"][-1] < 19.999
    e = np.array([v for v in f["traces"]["e"] if v is not None])
    assert len(e) >= 398 and np.allclose(e, -20e-6, atol=1e-9)
    assert f["run"]["max_abs_e"] == pytest.approx(20e-6, abs=1e-9)
    assert f["run"]["samples"] == 20_000
    assert f["last"]["p_l"] == 50e5
    text = json.dumps(f, allow_nan=False)      # what goes to the page is plain JSON
    # every trace at the resolution its unit needs (plot_window.JSON_DECIMALS), not at 1e-9:
    # 8 traces x 400 buckets' min and max in ~40 kB, not ~100 kB
    assert set(f["traces"]) == set(JSON_DECIMALS)
    assert len(text) < 50_000, len(text)
    x = [v for v in f["traces"]["x"] if v is not None]
    assert x and all(round(v, 7) == v for v in x)


def test_a_frame_of_kept_buckets_is_the_frame_reduced_anew():
    """The final buckets a window keeps from frame to frame give what reducing it all again does:
    over a moving window, after a window change and after the reference restarted."""
    kept = PlotWindow()
    feed(kept, 0, 12_000)
    for step in range(40):          # 40 frames, 20 ms of rows apart, some windows changed
        feed(kept, 12_000 + 20 * step, 20, x=lambda t: 0.25 + 0.01 * np.sin(7 * t))
        if step == 25:
            kept.set_window(7.3)
        if step == 30:              # a new trajectory: its reference overlaps what is held
            kept.add_reference([(12_000 + 20 * step) * MS], [0.3])
        f = kept.frame()
        anew = PlotWindow()
        for stream in ("samples", "reference", "command"):
            t, v = getattr(kept, stream).since(0)
            getattr(anew, stream).add(list(t), v)
        anew.origin_ns, anew.window_s = kept.origin_ns, kept.window_s
        assert f == anew.frame(), step


def test_window_is_clamped_and_nan_refused():
    w = PlotWindow()
    assert w.set_window(1.0) == 5.0 and w.set_window(600.0) == 60.0
    with pytest.raises(ValueError):
        w.set_window(math.nan)


def test_a_clock_restart_clears_the_old_stamps():
    w = PlotWindow()
    feed(w, 10_000, 1000)
    feed(w, 0, 100)                 # the simulator reset: time starts again at 0
    t, _ = w.samples.since(0)
    assert len(t) == 100 and t[-1] == 99 * MS


def test_an_hour_at_1_khz_allocates_nothing_that_stays():
    w = PlotWindow()
    feed(w, 0, 61_000)          # fill the rings once
    w.frame()
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(36):         # 36 x 100 s batches of 20 ms = an hour of rows
        for b in range(50):
            feed(w, 61_000 + k * 100_000 + b * 2000, 20)   # sparse stamps: same row count
        w.frame()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert grown < 200_000, f"{grown} bytes more after an hour of rows"


def test_csv_has_units_and_full_rate_rows():
    w = PlotWindow()
    feed(w, 0, 3000)
    text = window_csv(w, 1.0)
    lines = text.strip().split("\n")
    assert lines[0].startswith("stamp_ns,t_s,x_m,x_d_m,e_m,u_V,p_A_Pa")
    assert len(lines) == 1 + 1001
    row = dict(zip(lines[0].split(","), lines[-1].split(",")))
    assert float(row["e_m"]) == pytest.approx(-20e-6, abs=1e-9)
    assert float(row["u_V"]) == 1.5
    assert int(row["stamp_ns"]) == 2999 * MS and float(row["t_s"]) == pytest.approx(2.999)
    assert len(SAMPLE_FIELDS) == 7


def test_dead_man_zero_once_the_holds_stop():
    dm = DeadMan(hold_timeout_s=0.12)
    assert dm.hold("page1", 3.0, now=10.0) == ""
    assert dm.command(10.1) == 3.0
    assert dm.hold("page2", -3.0, now=10.1) == "another page holds the jog"
    assert dm.hold("page1", 3.0, now=10.1) == ""        # page1 repeats its hold
    assert dm.command(10.2) == 3.0           # 0.1 s after the hold: still held
    assert dm.command(10.2201) == 0.0        # 0.12 s without a hold: 0 V
    assert dm.holder is None
    assert "tripped" in dm.hold("page1", 3.0, now=10.23)     # a late hold does not restart it
    assert dm.command(10.23) == 0.0
    dm.release("page1", 10.24)                                # let go: it may press again
    assert dm.hold("page1", 3.0, now=10.25) == "" and dm.command(10.25) == 3.0
    dm.release("page1", 10.26)
    assert dm.hold("page2", -3.0, now=10.3) == ""
    dm.release("page1", 10.31)               # another page's release changes nothing
    assert dm.command(10.31) == -3.0
    dm.release("page2", 10.32)
    assert dm.command(10.32) == 0.0


def test_dead_man_trips_on_a_lapse_no_tick_saw():
    """A hold that comes after its page's deadline trips it even though no command() was asked
    in between (the desk's timer late): the gap counts, not when it is looked at."""
    dm = DeadMan(hold_timeout_s=0.12)
    dm.hold("page1", 3.0, now=10.0)
    assert "tripped" in dm.hold("page1", 3.0, now=10.13)
    assert dm.command(10.13) == 0.0 and dm.holder is None


@pytest.mark.parametrize("u", [math.nan, math.inf, 10.5, -11.0])
def test_dead_man_refuses_bad_jogs_with_zero(u):
    dm = DeadMan()
    dm.hold("p", 2.0, 0.0)
    assert dm.hold("p", u, 0.01) != ""
    assert dm.command(0.01) == 0.0


def test_access_loopback_only_without_a_token():
    assert access.bind_problem("127.0.0.1", "") == ""
    assert access.bind_problem("::1", "") == ""
    assert "desk.token" in access.bind_problem("0.0.0.0", "")
    assert "desk.token" in access.bind_problem("192.168.1.5", "short")
    assert access.bind_problem("192.168.1.5", "x" * 16) == ""
    assert "IP address" in access.bind_problem("rig-pc.lab", "x" * 16)
    assert access.token_required("0.0.0.0") and not access.token_required("127.0.0.1")
    assert access.token_ok("abc", "abc") and not access.token_ok("abd", "abc")


@pytest.mark.parametrize("text,reason", [
    ("not json", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"op": "explode"}', "unknown op"),
    ('{"op": "mode"}', "missing 'n'"),
    ('{"op": "mode", "n": 7}', "one of"),
    ('{"op": "mode", "n": true}', "integer"),
    ('{"op": "jog", "u": NaN}', "not a number"),
    ('{"op": "jog", "u": "3"}', "must be a number"),
    ('{"op": "manual", "on": 1}', "true or false"),
    ('{"op": "trajectory", "name": ""}', "non-empty"),
    ('{"op": "set_param", "node": "n", "name": "k1", "value": {"a": 1}}', "number, text"),
])
def test_bad_requests_are_refused_with_the_reason(text, reason):
    with pytest.raises(RequestError, match=reason):
        parse(text)


def test_good_requests():
    assert parse('{"op": "all_stop"}').op == "all_stop"
    assert parse('{"op": "mode", "n": 3}')["n"] == 3
    assert parse('{"op": "jog", "u": -2}')["u"] == -2.0
    assert parse('{"op": "set_param", "node": "c", "name": "k1", "value": 41.5}')["value"] == 41.5


class _Range:
    def __init__(self, lo, hi):
        self.from_value, self.to_value = lo, hi


class _Desc:
    def __init__(self, type_, description, fp=(), ir=(), read_only=False):
        self.type, self.description, self.read_only = type_, description, read_only
        self.floating_point_range, self.integer_range = list(fp), list(ir)


def test_tuning_rows_show_unit_and_range_and_hide_the_graph_s_own():
    names = ["gains.k1", "rate_hz", "use_sim_time", "qos_overrides./x.depth"]
    descs = [_Desc(3, "first gain [1/s]", fp=[_Range(0.1, 1000.0)]),
             _Desc(3, "control rate [Hz]", read_only=True),
             _Desc(1, ""), _Desc(2, "")]
    rows = parameter_rows(names, descs, [40.0, 1000.0, False, 10])
    assert [r["name"] for r in rows] == ["gains.k1", "rate_hz"]
    assert rows[0]["unit"] == "1/s" and rows[0]["low"] == 0.1 and rows[0]["high"] == 1000.0
    assert rows[1]["read_only"] is True
    assert unit_of("no unit") == ""


def test_values_for_a_set_take_the_parameter_s_type():
    assert value_for_set("k", 3, "41.5") == 41.5 and value_for_set("k", 3, 41) == 41.0
    assert value_for_set("n", 2, 4.0) == 4 and value_for_set("b", 1, "true") is True
    for code, bad in ((3, "abc"), (3, math.inf), (3, True), (2, 2.5), (1, "yes")):
        with pytest.raises(ValueError):
            value_for_set("p", code, bad)
    with pytest.raises(ValueError, match="ros2 param set"):
        value_for_set("pattern", 7, [1, 0])


def test_since_gives_the_rows_in_time_order_across_the_ring_s_wrap():
    from hyd_io_bridge.desk.plot_window import Stream
    s = Stream(("a",), 100)
    for start in range(0, 250, 30):                  # wraps twice, in uneven batches
        stamps = list(range(start, min(start + 30, 250)))
        s.add(stamps, np.array(stamps, dtype=float).reshape(-1, 1))
    for t0 in (0, 150, 160, 199, 200, 230, 249, 250):
        t, v = s.since(t0)
        want = np.arange(max(t0, 150), 250)
        assert np.array_equal(t, want) and np.array_equal(v[:, 0], want), t0
