"""The plant's equations solved by scipy `solve_ivp` with the input held per period (zero-order hold).

The yardstick for the fixed-step integrator: the same right-hand side and Jacobian
(PlantModel.derivatives / .jacobian), restarted at every change of the held input so the solver
never steps across a discontinuity. Used by the accuracy tests and the benchmark. No rclpy import.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .plant_model import PlantModel, PlantState, Ports
from .rig_params import RigParams

# absolute tolerances per state: m, m/s, Pa, Pa, Pa, m, m/s
ATOL_SCALE = np.array([1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-3, 1e-1])


def solve_held_input(prm: RigParams, s0: PlantState, ports: Ports, u_of: Callable[[int], float],
                     h: float, n: int, method: str = "Radau", rtol: float = 1e-9,
                     atol_factor: float | None = None) -> np.ndarray:
    """States at t = 0, h, ..., n h (array n+1 x 7) with input u_of(k) held on [k h, (k+1) h).

    atol defaults to rtol * ATOL_SCALE (a typical magnitude of each state)."""
    model = PlantModel(prm, s0, ports)
    atol = ATOL_SCALE * (rtol if atol_factor is None else atol_factor)
    y = np.array(s0.as_tuple())
    out = [y]
    k = 0
    while k < n:
        u = u_of(k)
        k2 = k + 1
        while k2 < n and u_of(k2) == u:
            k2 += 1
        jac = (lambda t, yy: model.jacobian(yy, u)) if method in ("Radau", "BDF", "LSODA") else None
        kwargs = {"jac": jac} if jac is not None else {}
        sol = solve_ivp(lambda t, yy: model.derivatives(yy, u), (k * h, k2 * h), y, method=method,
                        rtol=rtol, atol=atol, t_eval=np.arange(k + 1, k2 + 1) * h, **kwargs)
        if not sol.success:
            raise RuntimeError(f"solve_ivp ({method}) failed at t = {k * h:g} s: {sol.message}")
        out.extend(sol.y.T)
        y = sol.y[:, -1]
        k = k2
    return np.array(out)


def fixed_step_solution(prm: RigParams, s0: PlantState, ports: Ports, u_of: Callable[[int], float],
                        h: float, n: int) -> np.ndarray:
    """The same run with PlantModel.step (array n+1 x 7)."""
    model = PlantModel(prm, s0, ports)
    out = [s0.as_tuple()]
    for k in range(n):
        model.step(u_of(k), h)
        out.append(model.state_tuple())
    return np.array(out)
