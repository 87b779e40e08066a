"""The Modbus register map and the conversions at the I/O edge (Tables 5 and 11), and the
virtual rig's register image."""
import pytest

from hyd_io_bridge.register_map import RegisterMap, RegisterMapError
from hyd_io_bridge.virtual_rig import VirtualRigImage
from hyd_msgs_util.config_files import read_defaults
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

PARAMS = read_defaults("io_bridge", ["io_bridge.yaml"])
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


def test_table11_gains_at_full_scale():
    regs = RMAP.encode_inputs(0, 0.1, 315e5, 0.0, 0.0, 17.72e-3, False, True)
    assert regs[4] == 32767                      # p_A: 315 bar is one unit (clipped to +32767)
    assert regs[6] == 32767                      # z_act: 17.72 mm is one unit
    out = RMAP.encode_outputs(7, -10.0, 315e5, (1, 0, 0, 0, 0, 0, 1))
    assert out[2] == 0x10000 - 32768             # -10 V is -1 unit, two's complement
    assert out[3] == 32767                       # 315 bar desired load is one unit
    back = RMAP.decode_outputs(out)
    assert back.u == pytest.approx(-10.0) and back.answer_step == 7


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


def test_outputs_beyond_full_scale_are_named_not_clipped():
    """Table 11: 1/10 unit per volt, 1/315 unit per bar, full scale 1 unit -> +-10 V, 0..315 bar.
    A value the converter would clip is a problem the bridge refuses (never written)."""
    assert RMAP.pump_range_v == pytest.approx(10.0) and RMAP.load_range_pa == pytest.approx(315e5)
    assert RMAP.output_problem(u=10.0) == "" and RMAP.output_problem(load_pressure=50e5) == ""
    for u in (10.01, -11.0, float("nan"), float("inf")):
        assert "outside" in RMAP.output_problem(u=u)
    for p in (-1e5, 316e5, float("nan")):
        assert "outside" in RMAP.output_problem(load_pressure=p)
