"""The control core without ROS: the x3d derivation, guards, gain ramps, observers, and the test
set closed on the simulator core with its realistic sensors."""
import dataclasses
import math

import numpy as np
import pytest

from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.control.backstepping import BacksteppingController, force_demand
from hyd_backstepping.control.defaults import default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.control.estimators import DerivativeFilter, force_velocity
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig

PRM = default_rig_params()
GAINS, OBS = default_settings()
TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
TEST_SET = load_yaml(config_path("trajectories.yaml"))["test_set"]


def test_x3d_makes_v2_dot_what_eq46_requires():
    """V2' = rho1 e1 e1' + rho2 e2 e2' with the plant's x1' and x2' must equal
    -rho1 k1 e1^2 - rho2 k2 e2^2 + (rho2/m) e2 e3 for any state and reference."""
    rng = np.random.default_rng(4)
    g = dataclasses.replace(GAINS, rho1=2.0, rho2=0.03)  # ratios away from 1 so a slip would show
    for _ in range(200):
        x1, x2, x3 = 0.25 + rng.normal() * 1e-3, rng.normal() * 5e-3, 1.6e5 + rng.normal() * 2e4
        ref = (0.25 + rng.normal() * 1e-3, rng.normal() * 5e-3, rng.normal() * 1e-2)
        fric, f_load = 3596.0, 50e5 * PRM.A1
        e1, e2, x3d = force_demand(PRM, g, x1, x2, ref, fric, f_load)
        e3 = x3 - x3d
        x1_dot, x2_dot = x2, (x3 - PRM.Dv * x2 - fric - f_load) / PRM.m
        x2d_dot = ref[2] - g.k1 * (x2 - ref[1])  # eq. (45)
        v2_dot = g.rho1 * e1 * (x1_dot - ref[1]) + g.rho2 * e2 * (x2_dot - x2d_dot)
        want = -g.rho1 * g.k1 * e1 ** 2 - g.rho2 * g.k2 * e2 ** 2 + g.rho2 / PRM.m * e2 * e3
        assert v2_dot == pytest.approx(want, rel=1e-9, abs=1e-12 * abs(want) + 1e-30)


def sample(stamp, **kw):
    base = dict(x=0.25, p_a=52.2e5, p_b=1.98e5, p_l=50e5, alpha=0.0, end_left=False,
                end_right=False, x_raw=0.25)
    base.update(kw)
    return MeasuredSample(stamp_ns=stamp, **base)


def test_non_finite_input_gives_zero_volts_and_a_fault():
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS)
    for k in range(50):
        out = c.update(sample(k * 1_000_000), (0.2501, 0.0, 0.0, 0.0))
        assert not out.fault
    out = c.update(sample(50_000_000, p_a=math.nan), (0.2501, 0.0, 0.0, 0.0))
    assert out.u == 0.0 and "non-finite" in out.fault
    out = c.update(sample(51_000_000), (0.2501, 0.0, 0.0, 0.0))
    assert not out.fault and math.isfinite(out.u)


def test_output_is_saturated_to_the_pump_range():
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS)
    us = [c.update(sample(k * 1_000_000), (0.30, 0.0, 0.0, 0.0)).u for k in range(100)]
    assert max(abs(u) for u in us) == PRM.u_max  # a 50 mm error asks for more than 10 V


def test_force_velocity_matches_the_plant_in_steady_motion():
    from hyd_plant_sim.plant_model import steady_pressures
    for v in (1e-3, 6e-3, 12e-3):
        p_a, p_b = steady_pressures(PRM, v, 50e5)
        assert force_velocity(PRM, p_a, p_b, 50e5, v) == pytest.approx(v, rel=1e-9)


def test_derivative_filter_bridges_lost_samples():
    a, b = DerivativeFilter(150.0, 1e-3), DerivativeFilter(150.0, 1e-3)
    for k in range(200):
        a.update(0.01 * k * 1e-3)              # ramp of 0.01 /s, every sample
        if k % 5 == 0:
            b.update(0.01 * k * 1e-3, 5 if k else 1)   # every fifth sample only
    assert b.value == pytest.approx(a.value, rel=1e-6) == pytest.approx(0.01, rel=1e-6)


@pytest.mark.parametrize("name", TEST_SET)
def test_test_set_on_the_simulator_core_with_realistic_sensors(name):
    """Deterministic (seeded) runs of the loop the DDS acceptance runs: the 0.1 mm requirement
    and the 30 um aim."""
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS)
    r = run(TRAJ[name], c, PRM, SensorConfig(encoder_raw_offset=0.1234, encoder_offset=0.1234))
    assert r.faults == 0
    assert r.max_error < 30e-6, r.summary()
    assert r.max_u <= 10.0
    # the command is "relatively steady": sample-to-sample changes stay small
    assert np.sqrt(np.mean(np.diff(r.u) ** 2)) < 0.5


def test_gain_change_mid_run_ramps_in_without_a_jump():
    traj = TRAJ["sine-2mm-0.5Hz"]
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS)
    new = dataclasses.replace(GAINS, k1=25.0, k3=60.0, kf3=120.0)

    def change(k, sim):
        if k == 5000:
            c.set_gains(new, ramp_s=0.2)
    r = run(traj, c, PRM, SensorConfig(), on_step=change)
    du = np.abs(np.diff(r.u))
    around = du[4990:5250].max()
    elsewhere = np.percentile(du[1000:4900], 99.9)
    assert around < 2.0 * elsewhere, (around, elsewhere)
    assert c.gains == new
    assert r.max_error < REQUIREMENT


def test_model_mismatch_stays_within_the_requirement():
    """The plant 50 % stiffer oil and 20 % more damping than the controller assumes."""
    plant = dataclasses.replace(PRM, Eo=PRM.Eo * 1.5, Dv=PRM.Dv * 1.2)
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS)
    r = run(TRAJ["poly-10mm-2s"], c, PRM, SensorConfig(), plant_prm=plant)
    assert r.max_error < REQUIREMENT, r.summary()


def test_reference_buffer_after_a_clock_restart_keeps_only_points_of_the_new_clock():
    """A reset 120 ms into a graph's life: the old run's points for stamps 0..140 ms lie on the new
    clock's grid and within its horizon, but are the old run's x_d (here 0.250 m, the new run
    starts at 0.248 m) -- they must not be taken for the new run's. The new run's own points
    are kept whether they come before its first sample (the reference node saw the reset first)
    or after it."""
    from hyd_backstepping.control.tracking import ReferenceBuffer
    ms = 1_000_000
    hold_old, hold_new = (0.250, 0.0, 0.0, 0.0), (0.248, 0.0, 0.0, 0.0)

    def old_run() -> tuple[ReferenceBuffer, int]:
        refs = ReferenceBuffer(ms)
        for k in range(0, 121):                  # old clock: sample k, points up to k + 20 sent
            for j in range(max(k, (k - 1) + 21 if k else 0), k + 21):
                refs.add(j * ms, hold_old)
        return refs, refs.seq                    # seq when its last sample (120 ms) came

    # the reference node saw the new clock first: its points 0..20 ms are here before sample 0
    refs, at_last_sample = old_run()
    for j in range(0, 21):
        refs.add(j * ms, hold_new)
    refs.restart_clock(0, 1000 * ms, at_last_sample)
    assert all(refs.exact(j * ms) == hold_new for j in range(0, 21))
    assert all(refs.exact(k * ms) is None for k in range(21, 141))
    # the new clock's first sample came first: nothing old is kept, its points come later
    refs, at_last_sample = old_run()
    refs.restart_clock(0, 1000 * ms, at_last_sample)
    assert all(refs.exact(k * ms) is None for k in range(0, 141))
    refs.add(0, hold_new)
    assert refs.exact(0) == hold_new
    # old points that came after the old clock's last sample are still the old stream's
    refs, _ = old_run()
    at_last_sample = refs.seq
    refs.add(141 * ms, hold_old)
    refs.restart_clock(0, 1000 * ms, at_last_sample)
    assert refs.newest() is None
    # a new stream long before the restart (the reference node restarted by itself) is old too
    refs, _ = old_run()
    refs.add(100 * ms, hold_old)                 # back: a new stream on the old clock
    for j in range(101, 130):
        refs.add(j * ms, hold_old)
    refs.restart_clock(0, 1000 * ms, refs.seq)
    assert refs.newest() is None


def test_reference_buffer_ignores_the_old_streams_late_points_after_a_restart():
    """Real time, as seen: the reference node sends 0.2 s ahead, so points it made for the old
    clock can still arrive after the controller saw the restarted clock -- taken (or
    extrapolated) they were the old run's hold for the new run's samples (10 V, 0.6 mm). They
    are ignored until the new stream begins; a new stream drops every older point."""
    from hyd_backstepping.control.tracking import ReferenceBuffer
    ms = 1_000_000
    old, new = (0.245, 0.0, 0.0, 0.0), (0.248, 0.0, 0.0, 0.0)
    refs = ReferenceBuffer(ms)
    for j in range(0, 300):                       # old clock, 0.2 s ahead of its last sample
        refs.add(j * ms, old)
    at_last_sample = refs.seq
    s0 = 100 * ms + 250_000                       # the restarted clock: a new phase, real time
    refs.restart_clock(s0, 1000 * ms, at_last_sample)
    assert refs.newest() is None and refs.awaiting_stream
    for j in range(300, 320):                     # the old stream's last chunk, arriving late
        refs.add(j * ms, old)
    assert refs.newest() is None and refs.ignored == 20
    for j in range(0, 201):                       # the new stream (it starts before the old end)
        refs.add(s0 + j * ms, new)
    assert not refs.awaiting_stream
    assert refs.exact(s0) == new and refs.exact(s0 + 200 * ms) == new
    assert refs.exact(310 * ms) is None           # nothing of the old stream is left
    # a new stream while nothing restarted (the reference node saw a restart first) drops the rest
    refs.add(s0 + 50 * ms + 1, new)
    assert refs.newest() == s0 + 50 * ms + 1 and refs.exact(s0) is None


def test_reference_buffer_waits_for_a_new_stream_a_bounded_time():
    """A reference node that saw no restart (whatever the cause) must not leave the loop without
    references for good: after 0.5 s of the restarted clock its points count again."""
    from hyd_backstepping.control.tracking import ReferenceBuffer
    ms = 1_000_000
    refs = ReferenceBuffer(ms)
    for j in range(0, 300):
        refs.add(j * ms, (0.25, 0.0, 0.0, 0.0))
    refs.restart_clock(0, 1000 * ms, refs.seq)
    assert refs.awaiting_stream
    assert not refs.give_up_waiting(500 * ms, 500 * ms)
    refs.add(300 * ms, (0.25, 0.0, 0.0, 0.0))
    assert refs.newest() is None                   # still the old stream's
    assert refs.give_up_waiting(501 * ms, 500 * ms) and not refs.give_up_waiting(502 * ms, 500 * ms)
    refs.add(301 * ms, (0.25, 0.0, 0.0, 0.0))
    assert refs.exact(301 * ms) == (0.25, 0.0, 0.0, 0.0)
    # in lockstep the restarted clock crawls while its samples wait: wall time bounds it too
    refs.restart_clock(400 * ms, 1000 * ms, refs.seq)
    assert not refs.give_up_waiting(401 * ms, 500 * ms, waited_wall_ns=500 * ms)
    assert refs.give_up_waiting(401 * ms, 500 * ms, waited_wall_ns=501 * ms)


def test_reference_buffer_takes_a_first_stream_that_begins_after_a_restart():
    """A reference node that comes up after the controller saw the rig reset sends no old stream:
    its first points are the new stream (seen: a PID run started so crawled at 0.3 s per sample,
    each sample waiting for points that were being ignored)."""
    from hyd_backstepping.control.tracking import ReferenceBuffer
    ms = 1_000_000
    refs = ReferenceBuffer(ms)
    refs.restart_clock(5 * ms, 1000 * ms, refs.seq)  # samples, a reset, and no point yet
    assert refs.awaiting_stream
    for j in range(5, 205):
        refs.add(j * ms, (0.25, 0.0, 0.0, 0.0))
    assert not refs.awaiting_stream and refs.ignored == 0
    assert refs.exact(5 * ms) == (0.25, 0.0, 0.0, 0.0)
