"""Relay identification core (issue 5), no ROS: the relay, eq. (7.1)-(7.3) and Table 2 against
hand-computed values, the limit-cycle estimators on signals with known answers, and the sweep
on the simulated rig compared with its true (unquantised) position."""
import math

import numpy as np
import pytest

from hyd_backstepping.identification.on_simulator import run_sweep
from hyd_backstepping.identification.move_profile import MoveProfile
from hyd_backstepping.identification.sweep import (ABORTED, DONE, IdentificationSettings,
                                                  RelaySweep, fit_over_positions)
from hyd_backstepping.identification.limit_cycle import (DetectorSettings, OnlineDetector, fit_limit_cycle,
                                          level_crossings, limit_cycle_from_signal)
from hyd_backstepping.identification.relay import (RelayFeedback, critical_frequency, critical_gain,
                                    damping_ratio, ziegler_nichols)

STEP = 20e-6


# ---------------------------------------------------------------- formulas
def test_eq_7_1_to_7_3_against_hand_computed_values():
    # seed 004's own figures (position in sensor volts): M = 9 V, A_osc = 0.3436 V, T = 0.055 s
    # by hand: R = 36 / (pi 0.3436) = 33.350; R T = 1.8343; xi = 1.8343 / sqrt(157.914 + 3.3646)
    # = 0.14444; omega = 2 pi / (0.055 sqrt(1 - 0.020862)) = 115.450 rad/s
    r = critical_gain(9.0, 0.3436)
    assert r == pytest.approx(33.3503, rel=1e-5)
    xi = damping_ratio(r, 0.055)
    assert xi == pytest.approx(0.144436, rel=1e-5)
    assert critical_frequency(0.055, xi) == pytest.approx(115.4503, rel=1e-5)
    assert critical_frequency(0.1, 0.0) == pytest.approx(2 * math.pi / 0.1)


def test_hysteresis_correction_of_the_describing_function():
    # A = 5, eps = 3: sqrt(A^2 - eps^2) = 4, so R = 4 M / (4 pi) = M / pi
    assert critical_gain(2.0, 5.0, 3.0) == pytest.approx(2.0 / math.pi)
    assert critical_gain(2.0, 5.0, 0.0) == pytest.approx(8.0 / (5.0 * math.pi))
    with pytest.raises(ValueError):
        critical_gain(2.0, 3.0, 3.0)   # no oscillation can stay inside the hysteresis


def test_ziegler_nichols_table_2():
    g = ziegler_nichols(1000.0, 0.1)
    assert (g["P"].kp, g["P"].ti, g["P"].td) == (500.0, math.inf, 0.0)
    assert (g["PI"].kp, g["PI"].td) == (450.0, 0.0) and g["PI"].ti == pytest.approx(0.1 / 1.2)
    assert (g["PD"].kp, g["PD"].ti) == (400.0, math.inf) and g["PD"].td == pytest.approx(0.005)
    assert g["PID"].kp == 600.0 and g["PID"].ti == pytest.approx(0.05)
    assert g["PID"].td == pytest.approx(0.0125)
    assert g["PID"].ki == pytest.approx(600.0 / 0.05) and g["P"].ki == 0.0


def test_relay_switches_only_outside_the_hysteresis_and_refuses_bad_settings():
    r = RelayFeedback(5.0, hysteresis=1e-5, bias=0.5)
    assert r.update(0.0) == 5.5                      # starts high
    assert r.update(-0.5e-5) == 5.5                  # inside the band: keeps its value
    assert r.update(-1.5e-5) == -4.5 and r.switches == 1
    assert r.update(0.5e-5) == -4.5
    assert r.update(2e-5) == 5.5 and r.switches == 2
    for bad in (dict(amplitude=0.0), dict(amplitude=float("nan")), dict(amplitude=9.0, bias=2.0),
                dict(amplitude=1.0, hysteresis=-1.0)):
        with pytest.raises(ValueError):
            RelayFeedback(**bad)


# ---------------------------------------------------------------- estimators
def _triangle(t, period, amp):
    """A triangle wave of half peak-to-peak `amp` (its peaks are sharp: a hard case)."""
    ph = (t / period) % 1.0
    return amp * (4.0 * np.abs(ph - 0.5) - 1.0)


def test_offline_estimator_recovers_a_known_limit_cycle_through_filtering_and_quantisation():
    t = np.arange(0.0, 2.0, 1e-3)
    rng = np.random.default_rng(1)
    x = 0.25 + 140e-6 * np.sin(2 * np.pi * t / 0.0973) + 2e-6 * rng.standard_normal(len(t))
    xq = STEP * np.round(x / STEP)
    lc = limit_cycle_from_signal(t, xq, lowpass_hz=100.0)
    assert lc.period == pytest.approx(0.0973, rel=2e-3)
    assert lc.amplitude == pytest.approx(140e-6, rel=0.03)
    assert lc.center == pytest.approx(0.25, abs=5e-6)   # mean over 20.6 cycles: not whole
    with pytest.raises(ValueError):
        limit_cycle_from_signal(t, np.full_like(t, 0.25))    # no oscillation


def test_crossing_fit_beats_the_quantisation_of_a_cycle_locked_to_the_sample_grid():
    # period exactly 100 samples: every cycle is read identically, so the quantisation error of
    # the readings cannot average out -- the level crossings still carry the true curve
    t = np.arange(0.0, 0.8, 1e-3)
    for phase in np.linspace(0.0, 1.0, 7):
        x = 0.2 + 130e-6 * np.sin(2 * np.pi * t / 0.1 + phase) + 3.3e-6
        xq = STEP * np.round(x / STEP)
        lc = fit_limit_cycle(t, xq, 0.1, harmonics=7, step=STEP)
        assert lc.amplitude == pytest.approx(130e-6, rel=0.015), phase
        tc, xc = level_crossings(t, xq, STEP)
        true_at = 0.2 + 130e-6 * np.sin(2 * np.pi * tc / 0.1 + phase) + 3.3e-6
        assert np.max(np.abs(xc - true_at)) < 0.5e-3 * 2 * np.pi / 0.1 * 130e-6 + 1e-9


def test_online_detector_converges_on_a_steady_cycle_and_gives_up_on_a_growing_one():
    det = OnlineDetector(DetectorSettings(encoder_step=STEP))
    k = 0
    while det.state == "running":
        t = k * 1e-3
        x = 140e-6 * math.sin(2 * math.pi * t / 0.104)
        det.update(t, STEP * round(x / STEP), math.cos(2 * math.pi * t / 0.104) > 0)
        k += 1
    assert det.state == "converged"
    assert det.result.period == pytest.approx(0.104, rel=5e-3)
    assert det.result.amplitude == pytest.approx(140e-6, rel=0.03)
    assert det.cycles == 8    # 2 to settle + 6 that agree

    det = OnlineDetector(DetectorSettings(max_cycles=20))
    k = 0
    while det.state == "running" and k < 100000:
        t = k * 1e-3
        det.update(t, (1 + 2 * t) * 1e-4 * math.sin(2 * math.pi * t / 0.1),
                   math.cos(2 * math.pi * t / 0.1) > 0)
        k += 1
    assert det.state == "failed" and "20 cycles" in det.reason


# ---------------------------------------------------------------- the sweep on the simulated rig
def test_sweep_on_the_simulated_rig_matches_the_true_limit_cycle_within_3_percent():
    sweep, t, x_true, _ = run_sweep(IdentificationSettings(positions=(0.05, 0.25, 0.45)))
    assert sweep.state == DONE, sweep.reason
    assert [r.position for r in sweep.results] == [0.05, 0.25, 0.45]
    for r in sweep.results:
        lc = r.limit_cycle
        window = (t >= lc.t_start) & (t < lc.t_end)
        true = limit_cycle_from_signal(t[window], x_true[window])
        assert lc.period == pytest.approx(true.period, rel=0.03), r.position
        assert lc.amplitude == pytest.approx(true.amplitude, rel=0.03), r.position
        assert 5 * STEP < lc.amplitude < 0.5e-3     # well above the encoder step
        assert r.r_crit == pytest.approx(critical_gain(10.0, lc.amplitude))
    # the natural frequency depends on position: the cycle is slower towards the far end
    periods = [r.t_crit for r in sweep.results]
    assert periods[0] < periods[1] < periods[2]


def test_move_profile_is_continuous_within_its_speed_and_acceleration_and_ends_at_rest():
    dt = 1e-3
    for start, end, v_max, a in ((0.25, 0.05, 0.0125, 0.2), (0.10, 0.10 + 2e-4, 0.0125, 0.2),
                                 (0.30, 0.30, 0.01, 0.1)):
        prof = MoveProfile(start, end, 1.0, v_max, a)
        t = 1.0 + np.arange(-5, int(prof.duration / dt) + 10) * dt
        x, v = np.array([prof.at(tk) for tk in t]).T
        assert x[0] == start and x[-1] == end and v[0] == 0.0 and v[-1] == 0.0
        assert np.all(np.abs(v) <= v_max + 1e-12)
        assert np.all(np.abs(np.diff(v)) <= a * dt + 1e-9)            # bounded acceleration
        assert np.all(np.abs(np.diff(x)) <= v_max * dt + 1e-12)       # continuous position
        assert np.allclose(np.diff(x) / dt, 0.5 * (v[1:] + v[:-1]), atol=a * dt)  # v is x's rate
        assert np.all(np.sign(np.diff(x)) * np.sign(end - start) >= 0)   # no overshoot
    # the long move cruises at v_max; the short one is a triangle below it
    assert MoveProfile(0.25, 0.05, 0.0, 0.0125, 0.2).duration == pytest.approx(0.2 / 0.0125 + 0.0125 / 0.2)
    assert MoveProfile(0.1, 0.1002, 0.0, 0.0125, 0.2).duration == pytest.approx(2 * math.sqrt(2e-4 / 0.2))


def test_smooth_moves_keep_the_relay_results_and_follow_their_path():
    """The moves along the smooth path (slower than full flow here, 8 mm/s, so that the bound
    tells it from the P controller's 12.7 mm/s): T_crit and A_osc as accurate as with the P moves
    (within 3 % of the true limit cycle; T_crit also of the P sweep's), the piston's speed near the
    path's, not at full flow."""
    positions = (0.05, 0.25, 0.45)
    p_sweep, *_ = run_sweep(IdentificationSettings(positions=positions))
    smooth = IdentificationSettings(positions=positions, move_profile="smooth", move_speed=0.008)
    along = []   # per step: on the path, past its first 0.3 s (the relay's swing has died out)

    def on_step(k, sw):
        along.append(sw.state == "move" and sw.profile is not None
                     and 0.3 < k * 1e-3 - sw.profile.t0 < sw.profile.duration)
    sweep, t, x_true, _ = run_sweep(smooth, on_step=on_step)
    assert sweep.state == DONE, sweep.reason
    moving = np.array(along + [False] * (len(t) - 1 - len(along)))
    v = np.diff(x_true) / np.diff(t)
    # the P term adds what the feed-forward misses (seen: up to 8.9 mm/s catching up a lag of
    # 0.4 mm): bounded by the path's speed and well below the full flow the P moves run at
    full_flow = smooth.speed_per_volt * 10.0
    assert 0.008 * 0.9 < np.max(np.abs(v[moving])) < 0.75 * full_flow
    _, tp, xp, _ = run_sweep(IdentificationSettings(positions=positions[:2]))
    assert np.max(np.abs(np.diff(xp) / np.diff(tp))) > 0.95 * full_flow
    for r, rp in zip(sweep.results, p_sweep.results, strict=True):
        lc = r.limit_cycle
        window = (t >= lc.t_start) & (t < lc.t_end)
        true = limit_cycle_from_signal(t[window], x_true[window])
        assert lc.period == pytest.approx(true.period, rel=0.03), r.position
        assert lc.amplitude == pytest.approx(true.amplitude, rel=0.03), r.position
        # the cycle itself may differ from the P sweep's a little (at 0.05 m: 129 against
        # 122 um -- the bias measured at rest after another approach); the period does not
        assert lc.period == pytest.approx(rp.t_crit, rel=0.03), r.position
    with pytest.raises(ValueError, match="move profile"):
        RelaySweep(IdentificationSettings(move_profile="bang-bang"))
    with pytest.raises(ValueError, match="exceeds the full flow"):
        RelaySweep(IdentificationSettings(move_profile="smooth", move_speed=0.02))


def test_sweep_aborts_on_leaving_the_band_and_on_request_and_then_commands_zero():
    # a band narrower than the limit cycle: the relay test must stop, not carry on
    sweep, _, _, u = run_sweep(IdentificationSettings(positions=(0.25,), band=80e-6,
                                                       rest_band=50e-6))
    assert sweep.state == ABORTED and "left the band" in sweep.reason
    assert u[-1] == 0.0

    def abort_in_relay(k, sw):
        if sw.state == "relay" and sw.detector.cycles >= 2:
            sw.abort("all-stop")
    sweep, _, _, u = run_sweep(IdentificationSettings(positions=(0.25, 0.3)), on_step=abort_in_relay)
    assert sweep.state == ABORTED and sweep.reason == "all-stop" and not sweep.results
    assert u[-1] == 0.0 and sweep.update(99.0, 0.25) == 0.0


def test_bad_settings_and_samples_are_refused():
    with pytest.raises(ValueError):
        RelaySweep(IdentificationSettings(positions=()))
    with pytest.raises(ValueError):
        RelaySweep(IdentificationSettings(amplitude=12.0))
    sweep = RelaySweep(IdentificationSettings(positions=(0.25,)))
    sweep.update(0.0, 0.25)
    assert sweep.update(0.001, float("nan")) == 0.0 and sweep.state == ABORTED


def test_fits_over_positions_are_of_order_2_and_3():
    sweep, *_ = run_sweep(IdentificationSettings(positions=(0.05, 0.15, 0.25, 0.35, 0.45)))
    fits = fit_over_positions(sweep.results)
    assert len(fits.frequency) == 3 and len(fits.damping) == 4
    w = np.array([r.omega_crit for r in sweep.results])
    assert fits.frequency_rms < 0.1 * np.ptp(w)
    assert fit_over_positions(sweep.results[:3]) is None
