"""PID baseline core (issue 5), no ROS: derivative on measurement, anti-windup, safe output, and
the Ziegler-Nichols PID from a relay identification on the simulated rig's test set."""
import math

import numpy as np
import pytest

from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.identification.sweep import IdentificationSettings
from hyd_backstepping.control.pid import PidController, PidSettings
from hyd_backstepping.identification.relay import PidGains
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.rig_params import default_rig_params

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
TEST_SET = load_yaml(config_path("trajectories.yaml"))["test_set"]


def sample(x, k=0):
    return MeasuredSample(stamp_ns=k * 1_000_000, x=x, p_a=50e5, p_b=2e5, p_l=50e5, alpha=0.0,
                          end_left=False, end_right=False, x_raw=x)


def ref(x):
    return (x, 0.0, 0.0, 0.0)


def test_proportional_part_and_saturation():
    c = PidController(PidSettings(PidGains("P", 1000.0, math.inf, 0.0)), 1e-3)
    assert c.update(sample(0.25), ref(0.252)).u == pytest.approx(2.0)
    out = c.update(sample(0.25), ref(0.30))
    assert out.u == 10.0 and out.saturated


def test_derivative_acts_on_the_measurement_not_on_a_reference_step():
    c = PidController(PidSettings(PidGains("PD", 1000.0, math.inf, 0.01)), 1e-3)
    c.update(sample(0.25, 0), ref(0.25))
    # a reference step: only the proportional part moves
    assert c.update(sample(0.25, 1), ref(0.251)).u == pytest.approx(1.0)
    # a measured move of 1 um in 1 ms (1 mm/s) opposes it through the filtered derivative
    # by hand: Kp e = 0.999 V; -Kp Td dx/dt = -0.01 V through the filter a = h/(Td/N + h) = 0.5
    u = c.update(sample(0.250001, 2), ref(0.251)).u
    assert u == pytest.approx(0.999 - 0.005, abs=1e-9)


def test_anti_windup_keeps_the_integral_bounded_while_saturated():
    c = PidController(PidSettings(PidGains("PI", 1000.0, 0.05, 0.0)), 1e-3)
    u = [c.update(sample(0.25, k), ref(0.255)).u for k in range(5000)]  # 5 s at +5 mm error
    assert all(v == 10.0 for v in u[100:])   # saturated after the first 50 ms
    # back-calculation (Tt = Ti) settles the integral where Kp e / Ti = (v - u) / Tt: 10 V,
    # not the 500 V that 5 s x 100 V/s of plain integration would leave
    assert abs(c._i) < 10.0 + 1e-3
    # the error reverses: the output leaves saturation at once, not after unwinding
    assert c.update(sample(0.25, 5000), ref(0.2499)).u < 10.0


def test_non_finite_input_gives_zero_and_a_fault():
    c = PidController(PidSettings(PidGains("PID", 1000.0, 0.05, 0.01)), 1e-3)
    out = c.update(sample(float("nan")), ref(0.25))
    assert out.u == 0.0 and out.fault
    with pytest.raises(ValueError):
        PidController(PidSettings(PidGains("PID", -1.0, 0.05, 0.01)), 1e-3)
    with pytest.raises(ValueError):
        c.set_gains(PidGains("PID", 1.0, 0.0, 0.01))


def test_ziegler_nichols_pid_from_the_relay_test_is_stable_on_the_test_set():
    from hyd_backstepping.identification.on_simulator import run_sweep
    sweep, *_ = run_sweep(IdentificationSettings(positions=(0.25,)))
    gains = sweep.results[0].gains["PID"]
    prm = default_rig_params()
    for name in TEST_SET:
        r = run(TRAJ[name], PidController(PidSettings(gains), 1e-3), prm)
        # stable: bounded, settled error in the final hold; the 0.1 mm figure is the report's
        tail = np.abs(r.error[-500:])
        assert r.faults == 0 and np.all(np.isfinite(r.u))
        assert tail.max() < REQUIREMENT, (name, r.summary())
        assert r.max_error < 0.5e-3, (name, r.summary())
