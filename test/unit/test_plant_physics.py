"""Physical sanity of the plant model: the steady states the rig's data sheets imply."""
import numpy as np
import pytest

from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.plant_model import PlantModel, Ports, rest_state, steady_pressures, steady_speed
from hyd_plant_sim.rig_params import default_rig_params

H = 1e-3
PRM = default_rig_params()
TABLE = default_mode_table()


def ports(mode: int) -> Ports:
    m = TABLE.mode(mode)
    return Ports(m.port_a, m.port_b, m.load_side)


def run(model: PlantModel, u: float, seconds: float) -> np.ndarray:
    out = []
    for _ in range(int(round(seconds / H))):
        model.step(u, H)
        out.append(model.state.as_tuple())
    return np.array(out)


def test_full_swashplate_speed_is_pump_flow_over_area():
    m = PlantModel(PRM, rest_state(PRM, 0.05, 50e5, ports(1)), ports(1))
    traj = run(m, 10.0, 3.0)
    v_end = traj[-500:, 1].mean()
    expected = PRM.KQ * PRM.alpha_max / PRM.A1
    assert expected == pytest.approx(12.72e-3, rel=2e-3)  # 24 L/min over the 200 mm piston
    assert v_end == pytest.approx(expected, rel=5e-3)
    assert traj[-1, 5] == pytest.approx(PRM.alpha_max)  # swashplate at its limit, not beyond
    assert traj[:, 5].max() <= PRM.alpha_max


def test_steady_motion_pressures_follow_valve_and_force_balance():
    m = PlantModel(PRM, rest_state(PRM, 0.1, 50e5, ports(1)), ports(1))
    traj = run(m, 5.0, 2.0)
    v = traj[-1, 1]
    assert v == pytest.approx(steady_speed(PRM, PRM.kpu * 5.0), rel=2e-3)
    p_a, p_b = steady_pressures(PRM, v, 50e5)
    assert traj[-1, 2] == pytest.approx(p_a, abs=0.05e5)
    assert traj[-1, 3] == pytest.approx(p_b, abs=0.05e5)
    assert 2.5e5 < p_b < 2.8e5  # B drains 6.1 L/min through the valve: 1.6 bar over cracking


def test_holding_pressure_under_50_bar_load():
    s0 = rest_state(PRM, 0.25, 50e5, ports(1))
    # p_A A1 = p_B A2 + fc + p_L A1: about 52 bar holds the 50 bar load (rig.md §1a)
    assert s0.p_a == pytest.approx(52.2e5, abs=0.1e5)
    m = PlantModel(PRM, s0, ports(1))
    traj = run(m, 0.0, 1.0)
    assert np.abs(traj[:, 0] - 0.25).max() < 1e-6
    assert np.abs(traj[:, 2] - s0.p_a).max() < 0.01e5


def test_mode2_blocks_the_working_cylinder():
    m = PlantModel(PRM, rest_state(PRM, 0.2, 50e5, ports(1)), ports(1))
    run(m, 8.0, 1.0)
    x_switch = m.state.x
    assert m.state.v > 9e-3
    m.set_ports(ports(2))
    traj = run(m, 8.0, 2.0)  # the pump keeps its stroke: its flow goes over relief
    # it coasts only while chamber A's viscous overpressure (~12 bar at 10 mm/s) relaxes through the
    # oil's compliance: dx ~ dp V_A / (E A1) ~ 0.25 mm
    assert traj[-1, 0] - x_switch < 0.4e-3
    assert np.abs(traj[-1000:, 0] - traj[-1000, 0]).max() < 1e-6  # and holds
    assert np.abs(traj[-1000:, 1]).max() < 1e-5


def test_right_end_stop_switch_and_relief():
    m = PlantModel(PRM, rest_state(PRM, 0.47, 50e5, ports(1)), ports(1))
    traj = run(m, 10.0, 4.0)
    assert traj[:, 0].max() <= PRM.stroke
    assert traj[-1, 0] == PRM.stroke and traj[-1, 1] == 0.0
    # the pump keeps pushing: chamber A rises to the 250 bar relief and no further than its override
    assert traj[-1, 2] == pytest.approx(PRM.p_relief + PRM.KQ * PRM.alpha_max / PRM.k_relief, rel=0.02)
    assert traj[:, 2].max() < PRM.p_relief + 6e5


def test_left_end_stop_when_retracting():
    m = PlantModel(PRM, rest_state(PRM, 0.02, 50e5, ports(1)), ports(1))
    traj = run(m, -10.0, 6.0)  # the model's negative flow retracts (rig.md §1a)
    assert traj[:, 0].min() >= 0.0
    assert traj[-1, 0] == 0.0
    assert traj[:, 2].min() >= PRM.p_floor and traj[:, 3].min() >= PRM.p_floor


def test_mode3_load_cylinder_pushes_working_cylinder_back():
    m = PlantModel(PRM, rest_state(PRM, 0.3, 50e5, ports(1)), ports(3))
    traj = run(m, 0.0, 2.0)
    assert traj[-1, 0] < 0.3 - 5e-3
    assert traj[-1, 1] < 0


def test_mode5_lets_working_cylinder_forward():
    m = PlantModel(PRM, rest_state(PRM, 0.3, 50e5, ports(1)), ports(5))
    traj = run(m, 0.0, 2.0)
    assert traj[-1, 0] > 0.3 + 5e-3


def test_mode4_pump_into_b_retracts():
    m = PlantModel(PRM, rest_state(PRM, 0.3, 50e5, ports(1)), ports(4))
    traj = run(m, 5.0, 2.0)
    assert traj[-1, 1] < -1e-3


def test_load_pressure_follows_setpoint():
    m = PlantModel(PRM, rest_state(PRM, 0.25, 50e5, ports(2)), ports(2))
    m.p_l_setpoint = 80e5
    traj = run(m, 0.0, 0.5)
    assert traj[-1, 4] == pytest.approx(80e5, rel=1e-4)
    # first order with tau_load: 63 % after one time constant
    k = int(round(PRM.tau_load / H))
    assert traj[k - 1, 4] == pytest.approx(50e5 + 0.632 * 30e5, rel=0.01)


def test_plant_uses_the_shared_bulk_modulus_and_valve_law():
    """The plant writes eq. (7) out for speed: it must equal hydraulics.bulk_modulus (which the
    controller uses), and chamber B must drain by hydraulics.valve_outflow (eq. 9)."""
    from hyd_plant_sim.hydraulics import bulk_modulus, valve_outflow
    m = PlantModel(PRM, rest_state(PRM, 0.2, 50e5, ports(2)), ports(2))
    v = 0.004
    for p in (0.06e5, 1e5, 2e5, 10e5, 52e5, 200e5):
        y = (0.2, v, p, p, 50e5, 0.0, 0.0)
        d = m.derivatives(y, 0.0)  # mode 2: both ports blocked, only the piston moves the oil
        e_a = -d[2] * (PRM.V10 + PRM.A1 * 0.2) / (PRM.A1 * v)
        assert e_a == pytest.approx(bulk_modulus(p, PRM), rel=1e-12)
    m.set_ports(ports(1))
    y = (0.2, 0.0, 52e5, 4e5, 50e5, 0.0, 0.0)
    d = m.derivatives(y, 0.0)
    q_b = -d[3] * (PRM.V20 - PRM.A2 * 0.2) / bulk_modulus(4e5, PRM)
    assert q_b == pytest.approx(valve_outflow(4e5, PRM), rel=1e-12)
