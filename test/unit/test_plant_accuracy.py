"""The fixed-step ROS2 integrator against scipy's Radau (rtol 1e-9) on the same equations.

Acceptance (issue 2): over 2 s of step and sine valve inputs, position within 1 um and pressures
within 0.1 bar of the reference, at every 1 ms sample. The reference holds the input over each
period exactly as the fixed-step model does (zero-order hold), so both solve the same problem.
"""
import math

import numpy as np
import pytest

from hyd_msgs_util.valve_modes import LoadSide, Port
from hyd_plant_sim.plant_model import IPA, IPB, IPL, IX, PlantModel, Ports, rest_state
from hyd_plant_sim.reference_solution import fixed_step_solution, solve_held_input
from hyd_plant_sim.rig_params import default_rig_params

H = 1e-3
N = 2000
MODE1 = Ports(Port.PUMP, Port.TANK, LoadSide.A)


def step_input(k: int) -> float:
    return 0.0 if k * H < 0.1 else 9.0


def sine_input(k: int) -> float:
    return 6.0 * math.sin(2 * math.pi * 2.0 * k * H)


@pytest.mark.parametrize("u_of", [step_input, sine_input], ids=["step-9V", "sine-6V-2Hz"])
def test_fixed_step_matches_radau(u_of):
    prm = default_rig_params()
    s0 = rest_state(prm, 0.25, 50e5, MODE1)
    ours = fixed_step_solution(prm, s0, MODE1, u_of, H, N)
    ref = solve_held_input(prm, s0, MODE1, u_of, H, N, method="Radau", rtol=1e-9)
    # the run must actually move and load the chambers, or the comparison proves nothing
    assert np.ptp(ref[:, IX]) > 1e-3
    assert np.ptp(ref[:, IPA]) > 5e5
    err = np.abs(ours - ref).max(axis=0)
    assert err[IX] < 1e-6, f"position error {err[IX] * 1e6:.3f} um"
    for i, name in ((IPA, "p_A"), (IPB, "p_B"), (IPL, "p_L")):
        assert err[i] < 0.1e5, f"{name} error {err[i] / 1e5:.4f} bar"


def test_jacobian_matches_finite_differences():
    """The analytic Jacobian (used by the integrator) is the derivative of the equations."""
    prm = default_rig_params()
    m = PlantModel(prm, rest_state(prm, 0.2, 50e5, MODE1), MODE1)
    y = np.array([0.2, 0.006, 66e5, 4.3e5, 50e5, 0.008, 0.01])
    jac = m.jacobian(y, 4.0)
    for j in range(len(y)):
        d = max(abs(y[j]) * 1e-7, 1e-9)
        yp, ym = y.copy(), y.copy()
        yp[j] += d
        ym[j] -= d
        col = (m.derivatives(yp, 4.0) - m.derivatives(ym, 4.0)) / (2 * d)
        np.testing.assert_allclose(jac[:, j], col, rtol=1e-4, atol=1e-6 * np.abs(col).max() + 1e-12)
