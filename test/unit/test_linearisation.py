"""The plant linearised at rest (issue 5's comparison of the relay test with the phase crossover):
its integrating DC behaviour against the pump's flow gain, and the phase crossover against the
relay oscillation on the same simulated rig."""
import math

import numpy as np
import pytest

from hyd_backstepping.identification.sweep import IdentificationSettings
from hyd_plant_sim.linearisation import linearise, loop_phase, phase_crossover
from hyd_plant_sim.rig_params import default_rig_params

PRM = default_rig_params()


def test_low_frequency_gain_is_the_pump_flow_gain_over_the_piston_area():
    lp = linearise(PRM, 0.05, 50e5)
    w = 1e-3
    velocity_per_volt = (lp.response(np.array([w]))[0] * 1j * w).real
    expected = PRM.KQ * PRM.kpu / PRM.A1       # K_Q alpha per volt / A1: 12.7 mm/s at 10 V
    assert velocity_per_volt == pytest.approx(expected, rel=0.02)
    # an integrator: -90 degrees at low frequency
    assert loop_phase(lp, 0.05, 0.0) == pytest.approx(-math.pi / 2, abs=0.02)


def test_relay_oscillates_near_the_phase_crossover_of_the_linearised_plant():
    from hyd_backstepping.identification.on_simulator import run_sweep
    positions = (0.05, 0.25, 0.45)
    sweep, *_ = run_sweep(IdentificationSettings(positions=positions))
    for r in sweep.results:
        w180 = phase_crossover(linearise(PRM, r.position, 50e5), 1e-3)
        w_osc = 2 * math.pi / r.t_crit
        # describing function, the check valve on chamber B, the hold: within 20 %, not exact
        assert w_osc == pytest.approx(w180, rel=0.2), (r.position, w_osc, w180)
        assert w_osc < w180 * 1.05   # the nonlinearities slow the cycle down, never speed it up
