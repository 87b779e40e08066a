"""The Modbus register map and the conversions at the I/O edge (Tables 5 and 11), and the
virtual rig's register image. Full scale (issue 12, rule 8): outputs beyond it refused, never
clipped; +1 unit written as the top code; inputs at the top or bottom code unknown (NaN, named)."""
import math

import pytest

from hyd_io_bridge import bridge_params
from hyd_io_bridge.register_map import RegisterMap, RegisterMapError
from hyd_io_bridge.virtual_rig import VirtualRigImage
from hyd_msgs_util.config_files import read_defaults
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

PARAMS = read_defaults(bridge_params.NODE_NAME, bridge_params.CONFIG_FILES)
RMAP = RegisterMap.from_parameters(PARAMS)
ADC_BAR = 315.0 / 32768  # one converter count of pressure, bar


def test_inputs_round_trip_within_one_count():
    regs = RMAP.encode_inputs(123456, 0.3734, 52.2e5, 50.1e5, 2.0e5, 0.0085, True, False)
    inp = RMAP.decode_inputs(regs)
    assert inp.step == 123456
    assert inp.x_raw == pytest.approx(0.3734, abs=1e-12)
    for got, want in ((inp.p_a, 52.2e5), (inp.p_l, 50.1e5), (inp.p_b, 2.0e5)):
        assert abs(got - want) <= ADC_BAR * 1e5 / 2 + 1e-6
    assert abs(inp.alpha - 0.0085) <= 17.72e-3 / 32768 / 2 + 1e-12
    assert (inp.end_left, inp.end_right) == (True, False)


def test_table11_gains_at_full_scale_inputs_are_flagged_outputs_take_the_top_code():
    """One unit is 315 bar, 17.72 mm, 10 V. A converter shows a full-scale reading as its top code
    (the register cannot hold +32768): the decoded value is unknown, NaN, and the channel named."""
    regs = RMAP.encode_inputs(0, 0.1, 315e5, 0.0, 0.0, 17.72e-3, False, True)
    assert regs[4] == 32767 and regs[6] == 32767           # p_A, z_act: the converter's top code
    inp = RMAP.decode_inputs(regs)
    assert math.isnan(inp.p_a) and math.isnan(inp.alpha) and inp.over_range == ("p_A", "z_act")
    assert inp.p_l == 0.0 and inp.p_b == 0.0
    out = RMAP.encode_outputs(7, -10.0, 315e5, (1, 0, 0, 0, 0, 0, 1))
    assert out[2] == 0x10000 - 32768             # -10 V is -1 unit, two's complement
    assert out[3] == 32767                       # 315 bar desired load: +1 unit, the top code
    back = RMAP.decode_outputs(out)
    assert back.u == pytest.approx(-10.0) and back.answer_step == 7
    assert 0 < 315e5 - back.load_pressure <= 315e5 / 32768 + 1e-6   # one count short of nominal


def test_channels_sit_on_their_io_bits():
    regs = RMAP.encode_inputs(0, 0.1, 0, 0, 0, 0, end_left=True, end_right=True)
    assert regs[8] == 1 << 12 and regs[9] == 1 << (21 - 16)   # IO12, IO21
    for n in range(1, 6):
        pattern = default_mode_table().mode(n).pattern
        out = RMAP.encode_outputs(0, 0.0, 0.0, pattern)
        word = out[5] | out[6] << 16
        want = sum(1 << ch for ch, on in zip((1, 3, 5, 7, 9, 11, 13), pattern) if on)  # Table 5
        assert word == want
        assert RMAP.decode_outputs(out).pattern == pattern


def test_a_rig_without_p_b_reports_none():
    m = RegisterMap.from_parameters({**PARAMS, "io.has_p_b": False})
    assert m.decode_inputs(m.encode_inputs(0, 0.1, 1e5, 1e5, None, 0.0, False, False)).p_b is None


@pytest.mark.parametrize("change, words", [
    ({"io.registers.outputs": 4}, "overlap"),
    ({"io.channels.V3": 40}, "outside IO0..IO31"),
    ({"io.channels.V3": 1}, "two valves"),
])
def test_bad_maps_are_refused(change, words):
    with pytest.raises(RegisterMapError, match=words):
        RegisterMap.from_parameters({**PARAMS, **change})


def test_virtual_rig_image_steps_only_on_an_answer_to_its_step():
    prm = default_rig_params()
    init = InitialConditions(0.25, 50e5, 1.98e5, (0, 0, 0, 0, 0, 0, 0))
    sim = RigSimulator(prm, SensorConfig(encoder_raw_offset=0.1234, encoder_offset=0.1234),
                       default_mode_table(), init, 1_000_000)
    image = VirtualRigImage(sim, RMAP, lockstep=True)
    mode1 = default_mode_table().mode(1).pattern
    assert not image.write_outputs(RMAP.encode_outputs(5, 8.0, 50e5, mode1))   # not step 0
    assert sim.step_count == 0 and sim.mode.number == 1                        # valves applied
    for k in range(300):
        assert image.write_outputs(RMAP.encode_outputs(k, 8.0, 50e5, mode1))
    inp = RMAP.decode_inputs(image.inputs)
    assert inp.step == 300
    assert inp.x_raw - 0.1234 > 0.25 + 1e-3                                    # it moved forward
    assert inp.x_raw == pytest.approx(sim.last_sample.x_raw)


MODE2 = default_mode_table().mode(2).pattern
LSB_V = 10.0 / 32768  # one count of the pump valve output, V


def test_outputs_beyond_full_scale_are_refused_not_clipped():
    """Table 11: 1/10 unit per volt, 1/315 unit per bar, full scale 1 unit -> +-10 V, 0..315 bar.
    A value the converter would clip is refused with channel, value, unit and range -- by the
    check the bridge applies to each command and by the encoder itself (never written)."""
    assert RMAP.pump_range_v == pytest.approx(10.0) and RMAP.load_range_pa == pytest.approx(315e5)
    assert RMAP.output_problem(u=10.0) == "" and RMAP.output_problem(load_pressure=50e5) == ""
    for u in (10.01, -11.0, 10.0 + 0.6 * LSB_V, float("nan"), float("inf")):
        problem = RMAP.output_problem(u=u)
        assert "pump valve output" in problem and f"{u!r} V" in problem and "+-10 V" in problem
        with pytest.raises(RegisterMapError, match=r"output refused: pump command .* V outside "
                                                   r"the pump valve output's full scale \+-10 V"):
            RMAP.encode_outputs(0, u, 50e5, MODE2)
    for p in (-1e5, 316e5, float("nan")):
        assert "desired load output" in RMAP.output_problem(load_pressure=p)
        with pytest.raises(RegisterMapError, match=r"load setpoint .* bar outside the desired "
                                                   r"load output's \[0, 315\] bar"):
            RMAP.encode_outputs(0, 0.0, p, MODE2)


def test_top_code_within_rounding_of_full_scale_is_written():
    """+-1 unit nominal is +-32768 counts; a 16-bit register's top code is 32767: +10 V (and up
    to half a count beyond it, the rounding) is the top code, -10 V the bottom code -32768."""
    for u, counts in ((10.0, 32767), (10.0 + 0.4 * LSB_V, 32767), (10.0 - LSB_V, 32767),
                      (10.0 - 2 * LSB_V, 32766), (-10.0, -32768), (-10.0 - 0.4 * LSB_V, -32768)):
        out = RMAP.encode_outputs(0, u, 0.0, MODE2)
        assert out[2] == counts & 0xFFFF, (u, out[2])
        # within one count at +-10 V and inside (the top code), 1.5 within the rounding beyond
        err = abs(RMAP.decode_outputs(out).u - u)
        assert err <= LSB_V * (1.0001 if abs(u) <= 10.0 else 1.5001), (u, err)


@pytest.mark.parametrize("counts", [32769, 65536, 0, -1])
def test_adc_counts_per_unit_must_fit_16_bits(counts):
    with pytest.raises(RegisterMapError, match=rf"sensors.adc_counts_per_unit = {counts} does not put "
                                               r"\+-1 unit .* 16-bit signed register"):
        RegisterMap.from_parameters({**PARAMS, "sensors.adc_counts_per_unit": counts})


def test_a_module_with_headroom_passes_counts_up_to_the_top_code():
    """27648 counts per unit (a module with over-range headroom): +1 unit is 27648, written as
    such; readings between nominal full scale and the top code are readings."""
    m = RegisterMap.from_parameters({**PARAMS, "sensors.adc_counts_per_unit": 27648})
    assert m.encode_outputs(0, 10.0, 0.0, MODE2)[2] == 27648
    with pytest.raises(RegisterMapError, match="outside"):
        m.encode_outputs(0, 10.01, 0.0, MODE2)         # still beyond the converter's 10 V
    inp = m.decode_inputs(m.encode_inputs(0, 0.1, 320e5, 0.0, 0.0, 0.0, False, False))
    assert inp.over_range == () and inp.p_a == pytest.approx(320e5, abs=315e5 / 27648)


@pytest.mark.parametrize("bar_per_unit", [250.0, 200.0, 100.0])
def test_pressure_full_scale_must_lie_above_the_system_limit(bar_per_unit):
    """Issue 12, rule 1: at or below 250 bar full scale, no pressure above the limit can be read,
    so the selector's pressure limit could never trip over Modbus."""
    with pytest.raises(RegisterMapError, match=r"pressure_bar_per_unit = .* at or below the 250 bar "
                                               r"system limit.*could never trip"):
        RegisterMap.from_parameters({**PARAMS, "sensors.pressure_bar_per_unit": bar_per_unit})
    assert RegisterMap.from_parameters({**PARAMS, "sensors.pressure_bar_per_unit": 251.0})


@pytest.mark.parametrize("change, words", [
    ({"io.gains.control_unit_per_volt": 0.2}, r"full scale at \+-5 V, below the valve's \+-10 V"),
    ({"io.gains.control_unit_per_volt": 0.0}, "control_unit_per_volt = 0 unit/V must be finite and > 0"),
    ({"sensors.z_act_mm_per_unit": float("nan")}, "z_act_mm_per_unit = nan mm/unit must be finite"),
    ({"io.gains.load_unit_per_bar": -0.1}, "load_unit_per_bar = -0.1 unit/bar must be finite and > 0"),
    ({"sensors.encoder_step": 0.0}, "encoder_step = 0 m/count must be finite and > 0"),
    ({"io.gains.pump_max_pressure_unit": 1.5}, r"pump_max_pressure_unit = 1.5 unit outside .*\+-1 unit"),
])
def test_gains_that_make_no_sense_are_refused(change, words):
    with pytest.raises(RegisterMapError, match=words):
        RegisterMap.from_parameters({**PARAMS, **change})


INDEX = {"p_A": 4, "p_L": 5, "z_act": 6, "p_B": 7}   # register of each analogue input
FIELD = {"p_A": "p_a", "p_L": "p_l", "z_act": "alpha", "p_B": "p_b"}


@pytest.mark.parametrize("channel", ["p_A", "p_L", "z_act", "p_B"])
def test_an_input_at_full_scale_is_flagged_one_count_inside_is_a_reading(channel):
    base = RMAP.encode_inputs(9, 0.3, 52e5, 50e5, 2e5, 0.004, False, False)
    for code in (32767, -32768):
        regs = list(base)
        regs[INDEX[channel]] = code & 0xFFFF
        inp = RMAP.decode_inputs(regs)
        assert inp.over_range == (channel,)
        assert math.isnan(getattr(inp, FIELD[channel]))
        others = [getattr(inp, FIELD[c]) for c in FIELD if c != channel]
        assert all(math.isfinite(v) for v in others) and inp.step == 9
    per_unit = 17.72e-3 if channel == "z_act" else 315e5
    for code in (32766, -32767):
        regs = list(base)
        regs[INDEX[channel]] = code & 0xFFFF
        inp = RMAP.decode_inputs(regs)
        assert inp.over_range == ()
        assert getattr(inp, FIELD[channel]) == pytest.approx(code / 32768 * per_unit)


def test_over_range_reasons_name_the_sensor_and_its_full_scale():
    assert RMAP.over_range_text("p_A") == "p_A at full scale (315 bar): sensor over range"
    assert RMAP.over_range_text("z_act") == "z_act at full scale (17.72 mm): sensor over range"
    with pytest.raises(RegisterMapError, match="not an analogue input"):
        RMAP.over_range_text("x_c")


def test_a_rig_without_p_b_flags_nothing_on_its_register():
    m = RegisterMap.from_parameters({**PARAMS, "io.has_p_b": False})
    regs = m.encode_inputs(0, 0.1, 1e5, 1e5, None, 0.0, False, False)
    regs[INDEX["p_B"]] = 32767   # whatever the unused register holds
    inp = m.decode_inputs(regs)
    assert inp.p_b is None and inp.over_range == ()


def test_the_virtual_rig_saturates_as_a_converter_and_the_bridge_sees_it():
    """Beyond full scale the virtual rig shows what an I/O module shows, the top code -- which
    decodes as unknown, not as 315 bar; a non-finite reading is no converter's output."""
    regs = RMAP.encode_inputs(0, 0.1, 400e5, 50e5, -400e5, -0.03, False, False)
    assert regs[4] == 32767 and regs[7] == 0x8000 and regs[6] == 0x8000
    assert RMAP.decode_inputs(regs).over_range == ("p_A", "p_B", "z_act")
    with pytest.raises(RegisterMapError, match="p_L = nan"):
        RMAP.encode_inputs(0, 0.1, 50e5, float("nan"), 2e5, 0.0, False, False)
