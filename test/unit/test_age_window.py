"""The selector's loop-latency window (hyd_msgs_util.age_window, issue 16)."""
import math

import numpy as np
import pytest

from hyd_msgs_util.age_window import AgeWindow


def test_the_window_reports_median_p99_and_max_of_the_newest_ages_in_ms():
    w = AgeWindow(size=100)
    assert w.summary_ms() == {}
    for age in np.linspace(0.001, 0.1, 100):     # 1 .. 100 ms
        w.add(float(age))
    s = {k: float(v) for k, v in w.summary_ms().items()}
    assert s["command_age_p50_ms"] == pytest.approx(50.5)
    assert s["command_age_p99_ms"] == pytest.approx(99.01)
    assert s["command_age_max_ms"] == pytest.approx(100.0)
    for _ in range(100):                          # the ring: the old ages are gone
        w.add(0.002)
    assert w.summary_ms() == {"command_age_p50_ms": "2.000", "command_age_p99_ms": "2.000",
                              "command_age_max_ms": "2.000"}
    assert w.count == 200


def test_non_finite_ages_are_left_out_and_an_empty_window_is_refused():
    w = AgeWindow(size=4)
    for bad in (math.nan, math.inf, -math.inf):
        w.add(bad)
    assert w.count == 0 and w.summary_ms() == {}
    w.add(0.003)
    assert w.summary_ms()["command_age_max_ms"] == "3.000"
    with pytest.raises(ValueError, match="at least one"):
        AgeWindow(size=0)
