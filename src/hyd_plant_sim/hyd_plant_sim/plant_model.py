"""The rig's plant model (seed 000 eq. 21-22 with the two-cylinder coupling, eq. 16-20), SI units.

Long because the equations, their analytic Jacobian and the integrator that uses both are
checked against each other and against the seed together (test_plant_accuracy, test_plant_physics).

State y = (x, v, p_A, p_B, p_L, alpha, alpha_dot):
    x         piston position [m], 0 = fully retracted, `stroke` = fully extended
    v         piston velocity [m/s]
    p_A, p_B  working cylinder chamber pressures [Pa abs]
    p_L       load cylinder pressure [Pa abs], following its setpoint through the relief valve
    alpha     pump control-cylinder stroke [m] (swashplate), alpha_dot its rate [m/s]

Equations (ports as the valve mode connects them, see `Ports`):
    x'     = v
    m v'   = p_A A1 - p_B A2 - Dv v - F_fric(v) - F_load
    p_A'   = E(p_A) / (V10 + A1 x) * (Q_A - A1 v)
    p_B'   = E(p_B) / (V20 - A2 x) * (Q_B + A2 v)
    p_L'   = (p_L,set - p_L) / tau_load
    alpha'' = p1 alpha + p2 alpha' - p1 kpu u                                 (eq. 44e form)
with F_load = p_L A1 (load chamber A pushes back) or -p_L A2 (ring side pulls, mode 5),
F_fric = fc (eq. 21, constant) or fc tanh(v / v_coulomb), and the net inflows
    pump port:    Q = K_Q alpha - k_relief max(p - p_relief, 0)     (250 bar relief)
    tank port:    Q = -Q_valve(p) + k_suction max(Po - p, 0)         (eq. 9 + anti-cavitation check)
    blocked port: Q = 0.
Non-smooth limits: pressures stop at p_floor; alpha stops at +-alpha_max; the piston stops at 0 and
`stroke` (an inelastic stop that holds while the net force pushes into it).

Integration scheme -- why and what. The mechanics are stiff: the viscous pole sits at
-Dv/m ~ -1.0e4 1/s (explicit RK4 is unstable above ~0.27 ms steps), chamber B at full stroke holds
only 10 mL, and the valve root of eq. (9) has an infinite slope at its cracking point. `step` uses
the two-stage Rosenbrock method ROS2 (Verwer et al., 1999; gamma = 1 + 1/sqrt(2)): L-stable, second
order, one Jacobian per step and no Newton iteration, so the cost per step is fixed -- what a
real-time loop needs. The Jacobian is analytic, and its sparsity (the pump block feeds the
mechanics, p_L is decoupled, p_A and p_B couple only through v) reduces each linear solve to a few
scalar operations. The input u is held over the step (zero-order hold), as a digital controller
holds it. Limits are applied at step boundaries: contact with an end stop or the alpha limit is
decided at the start of the step and frozen through it, and state that crosses a limit is clamped
at the end. `derivatives`/`jacobian` give the same equations to a reference solver (scipy
solve_ivp, Radau), which the tests use to check the fixed-step scheme.

No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hyd_msgs_util.sample import GROUND_TRUTH_CHANNELS, GROUND_TRUTH_UNITS
from hyd_msgs_util.valve_modes import BLOCKED_HYDRAULICS, LoadSide, Port

from .hydraulics import bulk_modulus_slope, pressure_for_valve_outflow, valve_outflow_and_slope
from .rig_params import RigParams

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
"""ROS2's gamma: the L-stable choice."""

N_STATES = 7
IX, IV, IPA, IPB, IPL, IAL, IVA = range(N_STATES)
STATE_NAMES = GROUND_TRUTH_CHANNELS  # the ground-truth topic publishes the state in this order
STATE_UNITS = GROUND_TRUTH_UNITS

P_B_REST_DEFAULT_MARGIN = 0.05e5
"""Chamber B rests just below the valve's cracking pressure (any pressure up to it is an
equilibrium, rig.md §7): the default initial p_B is cracking pressure minus this [Pa]."""


@dataclass(frozen=True, slots=True)
class Ports:
    """What chamber A and chamber B are connected to, and which load chamber carries p_L."""

    port_a: Port
    port_b: Port
    load_side: LoadSide

    @classmethod
    def blocked(cls) -> "Ports":
        """Both working ports closed, load pushing back: the fail-closed configuration."""
        return cls(*BLOCKED_HYDRAULICS)


@dataclass(frozen=True, slots=True)
class PlantState:
    """Snapshot of the plant state, SI (see module docstring)."""

    x: float
    v: float
    p_a: float
    p_b: float
    p_l: float
    alpha: float
    alpha_dot: float

    def as_tuple(self) -> tuple[float, ...]:
        return (self.x, self.v, self.p_a, self.p_b, self.p_l, self.alpha, self.alpha_dot)


def rest_state(prm: RigParams, x: float, p_l: float, ports: Ports,
               p_b: float | None = None) -> PlantState:
    """The equilibrium at position `x` [m] with load pressure `p_l` [Pa] and the pump at zero stroke.

    p_B defaults to just below the cracking pressure; p_A then balances the forces
    (p_A A1 = p_B A2 + fc + F_load, with fc as the constant model gives it at rest: for the
    coulomb model the friction at rest is zero).
    """
    if p_b is None:
        p_b = max(prm.cracking_pressure - P_B_REST_DEFAULT_MARGIN, prm.p_floor)
    f_load = p_l * prm.A1 if ports.load_side is LoadSide.A else -p_l * prm.A2
    friction = prm.fc if prm.friction_model == "constant" else 0.0
    p_a = (p_b * prm.A2 + friction + f_load) / prm.A1
    return PlantState(x=x, v=0.0, p_a=max(p_a, prm.p_floor), p_b=p_b, p_l=p_l, alpha=0.0, alpha_dot=0.0)


# Jacobian entries the model can have, in the order `_evaluate` returns them. "va" is row v,
# column p_A; "aal" row p_A, column alpha; "vaal" row alpha_dot, column alpha; and so on.
JAC_ENTRIES = ("xv", "vv", "va", "vb", "vl", "ax", "av", "aa", "aal", "bx", "bv", "bb", "bal",
               "ll", "alva", "vaal", "vava")
_JAC_INDEX = {"x": IX, "v": IV, "a": IPA, "b": IPB, "l": IPL, "al": IAL, "va": IVA}


class PlantModel:
    """The rig plant with its fixed-step integrator. Mutable: `step` advances the state in place."""

    def __init__(self, prm: RigParams, state: PlantState, ports: Ports | None = None,
                 p_l_setpoint: float | None = None):
        self.prm = prm.check()
        self.p_l_setpoint = state.p_l if p_l_setpoint is None else p_l_setpoint
        self._y = list(state.as_tuple())
        self.time = 0.0
        self._coulomb = prm.friction_model == "coulomb"
        self._k = (prm.A1, prm.A2, prm.m, prm.Dv, prm.V10, prm.V20, prm.Po, prm.Eo, prm.kair,
                   prm.kair * prm.Eo, prm.p_floor, prm.tau_load, prm.p1, prm.p2, prm.p1 * prm.kpu)
        self.set_ports(ports or Ports.blocked())

    # ----------------------------------------------------------------- state access
    @property
    def state(self) -> PlantState:
        return PlantState(*self._y)

    def state_tuple(self) -> tuple[float, ...]:
        """The state as a plain tuple (x, v, p_A, p_B, p_L, alpha, alpha_dot): cheaper than `state`."""
        return tuple(self._y)

    def set_state(self, state: PlantState, time: float = 0.0) -> None:
        self._y = list(state.as_tuple())
        self.time = time

    def set_ports(self, ports: Ports) -> None:
        self.ports = ports
        # area on which p_L acts, signed so that v' gets -load_area * p_L / m
        self._load_area = self.prm.A1 if ports.load_side is LoadSide.A else -self.prm.A2

    # ----------------------------------------------------------------- model equations
    def _friction(self, v: float) -> tuple[float, float]:
        """(friction force [N], its slope d/dv [N s/m])."""
        prm = self.prm
        if not self._coulomb:
            return prm.fc, 0.0
        t = math.tanh(v / prm.v_coulomb)
        return prm.fc * t, prm.fc / prm.v_coulomb * (1.0 - t * t)

    def _net_force(self, y) -> float:
        prm = self.prm
        return (y[IPA] * prm.A1 - y[IPB] * prm.A2 - prm.Dv * y[IV] - self._friction(y[IV])[0]
                - self._load_area * y[IPL])

    def _contacts(self, y, u: float) -> tuple[bool, bool]:
        """(piston held by an end stop, control cylinder held at its limit) at state y."""
        prm = self.prm
        x, v = y[IX], y[IV]
        piston = False
        if x <= 0.0 and v <= 0.0 or x >= prm.stroke and v >= 0.0:
            f = self._net_force(y)
            piston = (x <= 0.0 and f <= 0.0) or (x >= prm.stroke and f >= 0.0)
        al, va = y[IAL], y[IVA]
        pump = False
        if al >= prm.alpha_max and va >= 0.0 or al <= -prm.alpha_max and va <= 0.0:
            acc = prm.p1 * al + prm.p2 * va - prm.p1 * prm.kpu * u
            pump = (al >= prm.alpha_max and acc >= 0.0) or (al <= -prm.alpha_max and acc <= 0.0)
        return piston, pump

    def _port_flow(self, port: Port, p: float, alpha: float) -> tuple[float, float, float]:
        """(net inflow [m^3/s], d inflow/dp, d inflow/d alpha) of a chamber at pressure p."""
        prm = self.prm
        if port is Port.PUMP:
            if p > prm.p_relief:
                return prm.KQ * alpha - prm.k_relief * (p - prm.p_relief), -prm.k_relief, prm.KQ
            return prm.KQ * alpha, 0.0, prm.KQ
        if port is Port.TANK:
            q, dq = valve_outflow_and_slope(p, prm)
            q, dq = -q, -dq
            if p < prm.Po:
                q += prm.k_suction * (prm.Po - p)
                dq -= prm.k_suction
            return q, dq, 0.0
        return 0.0, 0.0, 0.0

    def _evaluate(self, y, u: float, contacts: tuple[bool, bool], want_jac: bool):
        """Derivatives f(y) and, if asked, the Jacobian entries (JAC_ENTRIES order); contacts frozen.

        The hot path of the 1 kHz loop (two calls per step): constants come unpacked from one
        tuple and E(p) of eq. (7) is written out here rather than called, to save Python calls.
        Long because of that: split into functions, the step would cost their calls.
        """
        (A1, A2, m, Dv, V10, V20, Po, Eo, kair, kair_eo, p_floor, tau_load, p1, p2,
         p1kpu) = self._k
        x, v, pa, pb, pl, al, va = y
        piston_held, pump_held = contacts
        # Mechanics
        fric, dfric = self._friction(v) if self._coulomb else (self.prm.fc, 0.0)
        if piston_held:
            dx = dv = v = 0.0
        else:
            dx = v
            dv = (pa * A1 - pb * A2 - Dv * v - fric - self._load_area * pl) / m
        # Chamber A: E(p) = Eo (p/Po + kair) / (p/Po + kair Eo / p), p held at the floor
        vol_a = V10 + A1 * x
        pe = pa if pa > p_floor else p_floor
        e_a = Eo * (pe / Po + kair) / (pe / Po + kair_eo / pe)
        qa, dqa_dp, dqa_dal = self._port_flow(self.ports.port_a, pa, al)
        net_a = qa - A1 * v
        c_a = e_a / vol_a
        dpa = c_a * net_a
        floor_a = pa <= p_floor and dpa < 0.0
        if floor_a:
            dpa = 0.0
        # Chamber B
        vol_b = V20 - A2 * x
        pe = pb if pb > p_floor else p_floor
        e_b = Eo * (pe / Po + kair) / (pe / Po + kair_eo / pe)
        qb, dqb_dp, dqb_dal = self._port_flow(self.ports.port_b, pb, al)
        net_b = qb + A2 * v
        c_b = e_b / vol_b
        dpb = c_b * net_b
        floor_b = pb <= p_floor and dpb < 0.0
        if floor_b:
            dpb = 0.0
        # Load pressure and pump
        dpl = (self.p_l_setpoint - pl) / tau_load
        if pump_held:
            dal = dva = 0.0
        else:
            dal = va
            dva = p1 * al + p2 * va - p1kpu * u
        f = (dx, dv, dpa, dpb, dpl, dal, dva)
        if not want_jac:
            return f, None
        if piston_held:
            jxv = jvv = jva = jvb = jvl = 0.0
        else:
            jxv, jvv, jva, jvb, jvl = 1.0, -(Dv + dfric) / m, A1 / m, -A2 / m, -self._load_area / m
        prm = self.prm
        if floor_a:
            jax = jav = jaa = jaal = 0.0
        else:
            jax = -c_a * A1 / vol_a * net_a
            jav = 0.0 if piston_held else -c_a * A1
            jaa = bulk_modulus_slope(pa, prm) / vol_a * net_a + c_a * dqa_dp
            jaal = c_a * dqa_dal
        if floor_b:
            jbx = jbv = jbb = jbal = 0.0
        else:
            jbx = c_b * A2 / vol_b * net_b
            jbv = 0.0 if piston_held else c_b * A2
            jbb = bulk_modulus_slope(pb, prm) / vol_b * net_b + c_b * dqb_dp
            jbal = c_b * dqb_dal
        if pump_held:
            jalva = jvaal = jvava = 0.0
        else:
            jalva, jvaal, jvava = 1.0, p1, p2
        return f, (jxv, jvv, jva, jvb, jvl, jax, jav, jaa, jaal, jbx, jbv, jbb, jbal,
                   -1.0 / tau_load, jalva, jvaal, jvava)

    # ----------------------------------------------------------------- reference interface
    def derivatives(self, y, u: float) -> np.ndarray:
        """dy/dt at state y with input u [V] held, limits evaluated at y (for solve_ivp)."""
        f, _ = self._evaluate(tuple(y), u, self._contacts(y, u), False)
        return np.array(f)

    def jacobian(self, y, u: float) -> np.ndarray:
        """Full 7x7 Jacobian of `derivatives` (for solve_ivp's implicit methods)."""
        _, j = self._evaluate(tuple(y), u, self._contacts(y, u), True)
        jac = np.zeros((N_STATES, N_STATES))
        for key, val in zip(JAC_ENTRIES, j):
            row, col = _split_key(key)
            jac[_JAC_INDEX[row], _JAC_INDEX[col]] = val
        return jac

    # ----------------------------------------------------------------- fixed-step integrator
    @staticmethod
    def _solve(j: tuple, a: float, r) -> tuple[float, ...]:
        """Solve (I - a J) d = r exploiting the Jacobian's structure (see module docstring)."""
        (jxv, jvv, jva, jvb, jvl, jax, jav, jaa, jaal, jbx, jbv, jbb, jbal,
         jll, c11, c21, c22) = j
        r_x, r_v, r_a, r_b, r_l, r_al, r_va = r
        # pump block (alpha, alpha_dot): independent of the rest
        det = (1.0 - a * c22) - a * a * c11 * c21
        d_al = (r_al * (1.0 - a * c22) + a * c11 * r_va) / det
        d_va = (r_va + a * c21 * r_al) / det
        # load pressure: decoupled
        d_pl = r_l / (1.0 - a * jll)
        # mechanics + chambers, given d_al and d_pl: eliminate d_x, d_pa, d_pb, solve for d_v
        ra = r_a + a * (jaal * d_al + jax * r_x)
        ca = a * (jav + a * jax * jxv)
        da = 1.0 - a * jaa
        rb = r_b + a * (jbal * d_al + jbx * r_x)
        cb = a * (jbv + a * jbx * jxv)
        db = 1.0 - a * jbb
        rv = r_v + a * jvl * d_pl
        d_v = ((rv + a * (jva * ra / da + jvb * rb / db))
               / (1.0 - a * (jvv + jva * ca / da + jvb * cb / db)))
        return (r_x + a * jxv * d_v, d_v, (ra + ca * d_v) / da, (rb + cb * d_v) / db, d_pl,
                d_al, d_va)

    def step(self, u: float, h: float) -> None:
        """Advance the state by `h` seconds with pump valve voltage `u` [V] held (ROS2 scheme)."""
        y0 = self._y
        contacts = self._contacts(y0, u)
        if contacts[0]:
            y0[IV] = 0.0
        if contacts[1]:
            y0[IVA] = 0.0
        f0, j = self._evaluate(y0, u, contacts, True)
        a = GAMMA * h
        k1 = self._solve(j, a, f0)
        y1 = [yi + h * ki for yi, ki in zip(y0, k1)]
        f1, _ = self._evaluate(y1, u, contacts, False)
        k2 = self._solve(j, a, [fi - 2.0 * ki for fi, ki in zip(f1, k1)])
        h1, h2 = 1.5 * h, 0.5 * h
        y = [yi + h1 * k1i + h2 * k2i for yi, k1i, k2i in zip(y0, k1, k2)]
        self._apply_limits(y)
        self._y = y
        self.time += h

    def _apply_limits(self, y: list[float]) -> None:
        prm = self.prm
        if y[IX] < 0.0:
            y[IX] = 0.0
            y[IV] = max(y[IV], 0.0)
        elif y[IX] > prm.stroke:
            y[IX] = prm.stroke
            y[IV] = min(y[IV], 0.0)
        if y[IAL] > prm.alpha_max:
            y[IAL] = prm.alpha_max
            y[IVA] = min(y[IVA], 0.0)
        elif y[IAL] < -prm.alpha_max:
            y[IAL] = -prm.alpha_max
            y[IVA] = max(y[IVA], 0.0)
        p_floor = prm.p_floor
        for i in (IPA, IPB, IPL):
            if y[i] < p_floor:
                y[i] = p_floor


def _split_key(key: str) -> tuple[str, str]:
    """'vaal' -> ('va', 'al'); 'xv' -> ('x', 'v'): Jacobian entry keys are row+column names."""
    for row in ("va", "al", "x", "v", "a", "b", "l"):
        if key.startswith(row):
            rest = key[len(row):]
            if rest in ("x", "v", "a", "b", "l", "al", "va"):
                return row, rest
    raise KeyError(key)


def steady_speed(prm: RigParams, alpha: float) -> float:
    """Steady piston speed [m/s] with chamber A on the pump at stroke `alpha` [m]: K_Q alpha / A1."""
    return prm.KQ * alpha / prm.A1


def steady_pressures(prm: RigParams, v: float, p_l: float) -> tuple[float, float]:
    """(p_A, p_B) [Pa] in steady forward motion at speed v > 0 in mode 1 with load pressure p_l.

    B drains A2 v through the valve (eq. 9 inverted); A balances the forces.
    """
    p_b = pressure_for_valve_outflow(prm.A2 * v, prm)
    fric = prm.fc * math.tanh(v / prm.v_coulomb) if prm.friction_model == "coulomb" else prm.fc
    p_a = (p_b * prm.A2 + prm.Dv * v + fric + p_l * prm.A1) / prm.A1
    return p_a, p_b
