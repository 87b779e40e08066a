"""Reference trajectories: analytic derivatives, the test set's shapes, limits, files; the
reference generator's timing, start rules and restarts."""
import math

import numpy as np
import pytest

from hyd_msgs_util.service_reply import Reply

from hyd_backstepping.reference.generator import DONE, IDLE, RUNNING, ReferenceGenerator, Status
from hyd_backstepping.reference.trajectories import (Hold, Limits, Poly7, Sine, SmoothStep, Trajectory,
                                           TrajectoryError, load_trajectory_file,
                                           trajectories_from_mapping)
from hyd_msgs_util.config_files import config_path
from hyd_plant_sim.rig_params import default_rig_params

PRM = default_rig_params()
LIMITS = Limits(0.001, PRM.stroke - 0.001, PRM.max_speed, 0.1)
SHAPES = [Sine(0.005, 0.2, 15.0), SmoothStep(0.005, 0.15, 2.5), Poly7(0.1, 20.0), Hold(1.0)]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_derivatives_are_the_derivatives(shape):
    h = 1e-5
    for t in np.linspace(0.01, shape.duration - 0.01, 37):
        p = [shape.at(t + k * h, 0.2) for k in (-2, -1, 0, 1, 2)]
        for order in range(3):  # v from x, a from v, j from a: central differences
            col = [q[order] for q in p]
            num = (col[3] - col[1]) / (2 * h)
            assert num == pytest.approx(p[2][order + 1], rel=1e-5, abs=1e-9 * 10 ** order)


def test_poly7_starts_and_ends_at_rest_and_peaks_at_35_16():
    s = Poly7(0.1, 20.0)
    for t in (0.0, 20.0):
        x, v, a, j = s.at(t, 0.2)
        assert (v, a, j) == pytest.approx((0, 0, 0), abs=1e-15)
    assert s.at(20.0, 0.2)[0] == pytest.approx(0.3)
    v_peak = max(s.at(t, 0.0)[1] for t in np.linspace(0, 20, 2001))
    assert v_peak == pytest.approx(35 / 16 * 0.1 / 20.0, rel=1e-6)


def test_the_test_set_is_the_one_the_design_names():
    t = load_trajectory_file(config_path("trajectories.yaml"))
    w = 2 * math.pi * 0.2
    for tt in (0.0, 1.3, 7.7, 15.0):  # x_d = 0.25 m - 5 mm cos(2 pi 0.2 Hz t)
        assert t["sine-5mm-0.2Hz"].at(tt)[0] == pytest.approx(0.25 - 0.005 * math.cos(w * tt), abs=1e-12)
    assert t["sine-2mm-0.5Hz"].at(0.7)[0] == pytest.approx(0.25 - 0.002 * math.cos(math.pi * 0.7))
    assert (t["poly-100mm-20s"].start, t["poly-100mm-20s"].end, t["poly-100mm-20s"].duration) == \
        pytest.approx((0.2, 0.3, 22.0))
    assert (t["poly-10mm-2s"].start, t["poly-10mm-2s"].end, t["poly-10mm-2s"].duration) == \
        pytest.approx((0.245, 0.255, 4.0))
    for name in ("sine-5mm-0.2Hz", "sine-2mm-0.5Hz", "poly-100mm-20s", "poly-10mm-2s", "step-5mm",
                 "demo-sequence"):
        assert t[name].check(LIMITS) == "", name


@pytest.mark.parametrize("traj, words", [
    (Trajectory("out", 0.45, [Poly7(0.06, 10.0)]), "leaves the stroke"),
    (Trajectory("fast", 0.2, [Poly7(0.1, 5.0)]), "more than the rig's"),
    (Trajectory("shaky", 0.25, [Sine(0.0002, 5.0, 1.0)]), "acceleration"),  # 6 mm/s, 0.2 m/s^2
    (Trajectory("kink", 0.25, [Sine(0.002, 0.5, 0.5), Hold(1.0)]), "abruptly"),
])
def test_check_refuses_what_the_rig_cannot_follow(traj, words):
    assert words in traj.check(LIMITS)


@pytest.mark.parametrize("tree, words", [
    ({"trajectories": {"a": {"start": 0.2, "segments": [{"type": "zigzag"}]}}}, "unknown segment type"),
    ({"trajectories": {"a": {"start": 0.2, "segments": [{"type": "poly7", "distance": 0.1}]}}}, "lacks"),
    ({"trajectories": {"a": {"start": 0.2, "segments": [{"type": "hold", "duration": "long"}]}}}, "finite"),
    ({"trajectories": {"a": {"segments": []}}}, "start"),
    ({"nothing": 1}, "trajectories"),
])
def test_malformed_trajectory_files_say_why(tree, words):
    with pytest.raises(TrajectoryError, match=words):
        trajectories_from_mapping(tree, "t.yaml")


def gen(**kw):
    t = {"up": Trajectory("up", 0.25, [Poly7(0.01, 2.0)]), "fast": Trajectory("fast", 0.25, [Poly7(0.1, 1.0)])}
    g = ReferenceGenerator(t, LIMITS, 1_000_000, start_tolerance=0.5e-3, lead=5, **kw)
    assert g.select("up") == ""
    return g


def test_generator_sends_ahead_once_per_stamp():
    g = gen()
    first = g.on_sample(10_000_000, 0.25)
    assert [s for s, _ in first] == [10_000_000 + k * 1_000_000 for k in range(6)]
    nxt = g.on_sample(11_000_000, 0.25)
    assert [s for s, _ in nxt] == [16_000_000]
    assert all(p == (0.25, 0.0, 0.0, 0.0) for _, p in first + nxt)  # holding while idle


def test_generator_start_rules_run_and_hold_the_end():
    g = gen()
    r = g.request_start()
    assert not r.done and "no sample" in r.message
    g.on_sample(0, 0.2535)
    r = g.request_start()
    assert not r.done and "move it there first" in r.message
    assert "no trajectory" in g.select("missing")
    assert "more than the rig's" in g.select("fast")
    g.on_sample(1_000_000, 0.2502)
    assert g.request_start() == Reply.ok("up starts at the next sample")
    # idempotent: asked again before it took effect, and while it runs: done already, no change
    assert g.request_start() == Reply.already("up is already running")
    out = g.on_sample(2_000_000, 0.2502)
    assert g.state == RUNNING and g.start_ns == out[0][0]  # starts at the first stamp not yet sent
    t_start = g.start_ns
    assert g.request_start() == Reply.already("up is already running")
    g.on_sample(3_000_000, 0.2502)
    assert g.start_ns == t_start      # the repeat did not start it again
    t0 = g.start_ns
    for k in range(1, 2200):
        for stamp, p in g.on_sample(2_000_000 + k * 1_000_000, 0.25):
            assert p == pytest.approx(g.selected.at((stamp - t0) * 1e-9) if stamp - t0 < 2e9 else
                                      (0.26, 0, 0, 0))
    assert g.state == DONE and g.hold == pytest.approx(0.26)
    st = Status.parse(g.status().text())
    assert (st.trajectory, st.state, st.start_ns) == ("up", DONE, t0)


def test_generator_takes_fast_motion_after_lost_samples_for_motion():
    g = gen()
    g.on_sample(1_000_000, 0.25)
    g.request_start()
    g.on_sample(2_000_000, 0.25)
    g.on_sample(202_000_000, 0.2524)  # 200 ms unseen at up to 12.7 mm/s: 2.4 mm is possible
    assert g.state == RUNNING and g.restarts == 0


@pytest.mark.parametrize("next_stamp, x", [(500_000, 0.25), (3_500_000, 0.25), (3_000_000, 0.262)],
                         ids=["clock back", "off the grid", "position jump"])
def test_generator_restarts_when_the_rig_does(next_stamp, x):
    g = gen()
    g.on_sample(1_000_000, 0.25)
    g.request_start()
    g.on_sample(2_000_000, 0.25)
    assert g.state == RUNNING
    out = g.on_sample(next_stamp, x)
    assert g.state == IDLE and g.hold == x and g.restarts == 1
    assert out[0] == (next_stamp, (x, 0.0, 0.0, 0.0))


def test_generator_stop_holds_the_last_point_sent():
    g = gen()
    g.on_sample(1_000_000, 0.25)
    g.request_start()
    for k in range(2, 800):
        g.on_sample(k * 1_000_000, 0.25)
    last_sent = g.point(g._last_sent)[0]
    assert g.request_stop().done and g.request_stop().changed is False   # a repeat: done already
    assert g.hold == last_sent and g.state == "stopped"
    assert g.request_stop() == Reply.already("no trajectory is running")
