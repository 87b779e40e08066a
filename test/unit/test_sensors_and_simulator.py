"""Sensor model and the ROS-free simulator core: quantisation, offset, noise, command refusal, lockstep."""
import math

import pytest

from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.plant_model import PlantState
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig, SensorModel
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

PRM = default_rig_params()
MODE1 = (1, 0, 0, 0, 0, 0, 1)


def state(x=0.25, pa=52e5):
    return PlantState(x=x, v=0.0, p_a=pa, p_b=2e5, p_l=50e5, alpha=0.001, alpha_dot=0.0)


def test_encoder_quantises_with_raw_offset():
    cfg = SensorConfig(encoder_step=20e-6, encoder_raw_offset=0.123456, encoder_offset=0.123456,
                       pressure_noise_std=0.0, alpha_noise_std=0.0)
    s = SensorModel(cfg).measure(state(x=0.2500111), 0)
    assert s.x_raw / 20e-6 == pytest.approx(round(s.x_raw / 20e-6), abs=1e-6)  # on the 20 um grid
    assert abs(s.x - 0.2500111) <= 10e-6 + 1e-12  # within half a step of the truth
    assert s.x_raw == pytest.approx(s.x + 0.123456)


def test_uncalibrated_offset_shows_in_position():
    cfg = SensorConfig(encoder_raw_offset=0.1, encoder_offset=0.0, pressure_noise_std=0.0)
    s = SensorModel(cfg).measure(state(x=0.25), 0)
    assert s.x == pytest.approx(0.35, abs=10e-6)


def test_noise_repeats_with_seed_and_differs_between_seeds():
    def series(seed):
        m = SensorModel(SensorConfig(seed=seed))
        return [m.measure(state(), k).p_a for k in range(50)]
    a, b, c = series(7), series(7), series(8)
    assert a == b
    assert a != c
    spread = max(a) - min(a)
    assert 0.05e5 < spread < 0.5e5  # sigma 0.05 bar over 50 draws


def test_adc_quantisation_of_pressure():
    m = SensorModel(SensorConfig(pressure_noise_std=0.0, adc_quantisation=True))
    s = m.measure(state(pa=52.123456e5), 0)
    step = 315e5 / 32768
    assert s.p_a / step == pytest.approx(round(s.p_a / step), abs=1e-6)
    assert abs(s.p_a - 52.123456e5) <= step / 2 + 1e-6


def test_end_switches_and_missing_p_b():
    cfg = SensorConfig(measure_p_b=False, end_switch_band=0.5e-3)
    m = SensorModel(cfg)
    assert m.measure(state(x=0.0002), 0).end_left
    assert m.measure(state(x=0.4996), 0).end_right
    mid = m.measure(state(x=0.25), 0)
    assert not mid.end_left and not mid.end_right
    assert mid.p_b is None and "p_B" not in mid.channel_names()


def make_sim(**kw) -> RigSimulator:
    init = InitialConditions(x=0.25, p_l=50e5, p_b=1.98e5, pattern=MODE1)
    return RigSimulator(PRM, SensorConfig(seed=3), default_mode_table(), init, 1_000_000, **kw)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 10.5, -11.0])
def test_bad_pump_voltage_refused_and_last_valid_holds(bad):
    sim = make_sim()
    assert sim.command_pump(4.0) == ""
    reason = sim.command_pump(bad)
    assert reason and sim.u == 4.0
    assert sim.counters.refused["pump"] == 1


def test_bad_valve_patterns_refused_unknown_pattern_blocks():
    sim = make_sim()
    assert "7 entries" in sim.command_valves([1, 0, 1])
    assert "0 or 1" in sim.command_valves([1, 0, 0, 0, 0, 0, 2])
    assert sim.mode.number == 1
    assert sim.command_valves([1, 1, 1, 1, 1, 1, 1]) == ""
    assert sim.mode is None and "blocked" in sim.describe_mode()
    x0 = sim.truth()[0]
    sim.command_pump(10.0)
    for _ in range(500):
        sim.step()
    assert abs(sim.truth()[0] - x0) < 1e-6  # fail closed: ports blocked


def test_bad_load_setpoint_refused():
    sim = make_sim()
    assert sim.command_load(-1.0)
    assert sim.command_load(400e5)
    assert sim.command_load(math.nan)
    assert sim.command_load(80e5) == "" and sim.plant.p_l_setpoint == 80e5


def test_lockstep_advances_once_per_answer_to_the_current_sample():
    sim = make_sim()
    s0 = sim.last_sample
    s1 = sim.lockstep(s0.stamp_ns, 5.0)
    assert s1 is not None and s1.stamp_ns == 1_000_000
    assert sim.lockstep(s0.stamp_ns, 5.0) is None  # a second answer to the same sample
    assert sim.lockstep(s1.stamp_ns + 1, 5.0) is None  # an answer to a sample never sent
    s2 = sim.lockstep(s1.stamp_ns, math.nan)  # refused value: time advances, 5 V holds
    assert s2.stamp_ns == 2_000_000 and sim.u == 5.0


def test_reset_repeats_the_run_exactly():
    sim = make_sim()
    def run():
        out = []
        sim.command_pump(3.0)
        for _ in range(300):
            out.append(sim.step())
        return out
    a = run()
    sim.reset()
    assert sim.time_ns == 0 and sim.u == 0.0
    b = run()
    assert a == b
