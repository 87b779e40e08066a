"""Constitutive relations of the rig's oil and valves, SI in and out (seed 000 eq. 7 and 9).

Shared by the plant model and by the controller's model terms, so both use one formula.
No rclpy import.
"""
from __future__ import annotations

import math

from hyd_msgs_util.units import M3S_PER_LPM, PA_PER_BAR

from .rig_params import RigParams

VALVE_ARG_MIN = 1.0e-2
"""Smallest (L/min)^2 under the valve root used for its slope: caps dQ/dp at the cracking point,
where the square root's slope is infinite (only the Jacobian uses it, the flow itself is exact)."""


def bulk_modulus(p: float, prm: RigParams) -> float:
    """Effective bulk modulus E(p) [Pa] of oil with entrained air, eq. (7).

    E(p) = Eo (p/Po + kair) / (p/Po + kair*Eo/p): 198 bar at 1 bar, 15 505 bar at 50 bar. `p` is
    absolute [Pa] and is held at the floor p_floor so that E stays positive.
    """
    p = max(p, prm.p_floor)
    r = p / prm.Po
    return prm.Eo * (r + prm.kair) / (r + prm.kair * prm.Eo / p)


def bulk_modulus_slope(p: float, prm: RigParams) -> float:
    """dE/dp [1] of eq. (7) at absolute pressure `p` [Pa] (0 below the floor)."""
    if p <= prm.p_floor:
        return 0.0
    r = p / prm.Po
    ke = prm.kair * prm.Eo
    den = r + ke / p
    return prm.Eo * (den / prm.Po - (r + prm.kair) * (1.0 / prm.Po - ke / (p * p))) / (den * den)


def valve_outflow(p: float, prm: RigParams) -> float:
    """Flow [m^3/s] out of a chamber at absolute pressure `p` [Pa] to tank through a directional valve.

    Eq. (9) in the manual's units: Q[L/min] = sqrt(kqb1*(p - Po)[bar] + kqb2), 0 when the root's
    argument is negative (below the cracking pressure, about 2.04 bar abs).
    """
    arg = prm.kqb1 * (p - prm.Po) / PA_PER_BAR + prm.kqb2
    return math.sqrt(arg) * M3S_PER_LPM if arg > 0.0 else 0.0


def valve_outflow_slope(p: float, prm: RigParams) -> float:
    """d(valve_outflow)/dp [m^3/(s*Pa)], capped near the cracking point (see VALVE_ARG_MIN)."""
    arg = prm.kqb1 * (p - prm.Po) / PA_PER_BAR + prm.kqb2
    if arg <= 0.0:
        return 0.0
    return prm.kqb1 / PA_PER_BAR * M3S_PER_LPM / (2.0 * math.sqrt(max(arg, VALVE_ARG_MIN)))


def valve_outflow_and_slope(p: float, prm: RigParams) -> tuple[float, float]:
    """(valve_outflow, valve_outflow_slope) at `p` with one square root (the plant's hot path)."""
    arg = prm.kqb1 * (p - prm.Po) / PA_PER_BAR + prm.kqb2
    if arg <= 0.0:
        return 0.0, 0.0
    root = math.sqrt(arg)
    slope_root = root if arg > VALVE_ARG_MIN else math.sqrt(VALVE_ARG_MIN)
    return root * M3S_PER_LPM, prm.kqb1 / PA_PER_BAR * M3S_PER_LPM / (2.0 * slope_root)


def pressure_for_valve_outflow(q: float, prm: RigParams) -> float:
    """Inverse of valve_outflow: chamber pressure [Pa abs] that passes flow `q` >= 0 [m^3/s]."""
    q_lpm = q / M3S_PER_LPM
    return prm.Po + (q_lpm * q_lpm - prm.kqb2) / prm.kqb1 * PA_PER_BAR
