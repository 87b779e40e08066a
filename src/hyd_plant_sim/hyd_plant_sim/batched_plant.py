"""The plant model and the rig's sensors over an array of parameter sets at once (issue 15's
robustness runs): column j of every array is one rig. SI units; no rclpy import.

The same equations, integrator (ROS2, frozen contacts, limits at step boundaries) and sensor
model as plant_model.PlantModel and sensors.SensorModel, written over numpy arrays instead of
floats, for valve mode 1 only (chamber A on the pump, B to tank, the load in chamber A: the mode
the position controller runs in). Branches become masks; each line follows its scalar
counterpart in the same order of operations, so that a column reproduces a one-by-one run to
rounding (test_batched_loop checks it to 0.1 um of tracking error). Per step the cost is that of
a few hundred numpy operations whatever the number of columns: the columns come almost free.
The sensors over columns: batched_sensors.py.

Long because it holds two versions of the step side by side -- the general one with the masks of
every limit and the free one (no column near a limit: the common case, a third of the numpy calls)
-- which must both stay equal to PlantModel.step (test_batched_loop checks both).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hyd_msgs_util.units import M3S_PER_LPM, PA_PER_BAR

from .hydraulics import VALVE_ARG_MIN
from .plant_model import GAMMA, PlantModel
from .rig_params import RigParams

_LOW_ROWS = [0, 2, 3, 5]
_HIGH_ROWS = [0, 2, 5]
_FIELDS = ("m", "Dv", "fc", "v_coulomb", "A1", "A2", "V10", "V20", "kqb1", "kqb2", "Po", "KQ",
           "Eo", "kair", "p1", "p2", "kpu", "alpha_max", "u_max", "stroke", "p_relief",
           "k_relief", "k_suction", "p_floor", "tau_load")


class ParamArrays:
    """RigParams fields as arrays over the columns (attribute access as on RigParams)."""

    def __init__(self, prms: Sequence[RigParams]):
        for name in _FIELDS:
            setattr(self, name, np.array([getattr(p, name) for p in prms], dtype=float))
        self.coulomb = np.array([p.friction_model == "coulomb" for p in prms])
        self.kair_eo = self.kair * self.Eo
        self.p1kpu = self.p1 * self.kpu


def bulk_modulus(p: np.ndarray, k: ParamArrays) -> np.ndarray:
    """hydraulics.bulk_modulus over arrays."""
    p = np.maximum(p, k.p_floor)
    r = p / k.Po
    return k.Eo * (r + k.kair) / (r + k.kair * k.Eo / p)


def bulk_modulus_slope(p: np.ndarray, k: ParamArrays) -> np.ndarray:
    """hydraulics.bulk_modulus_slope over arrays."""
    r = p / k.Po
    ke = k.kair * k.Eo
    den = r + ke / p
    s = k.Eo * (den / k.Po - (r + k.kair) * (1.0 / k.Po - ke / (p * p))) / (den * den)
    return np.where(p <= k.p_floor, 0.0, s)


def valve_outflow(p: np.ndarray, k: ParamArrays) -> np.ndarray:
    """hydraulics.valve_outflow over arrays."""
    arg = k.kqb1 * (p - k.Po) / PA_PER_BAR + k.kqb2
    return np.sqrt(np.maximum(arg, 0.0)) * M3S_PER_LPM


def _valve_outflow_and_slope(p: np.ndarray, k: ParamArrays) -> tuple[np.ndarray, np.ndarray]:
    arg = k.kqb1 * (p - k.Po) / PA_PER_BAR + k.kqb2
    open_ = arg > 0.0
    root = np.sqrt(np.maximum(arg, 0.0))
    slope_root = np.where(arg > VALVE_ARG_MIN, root, np.sqrt(VALVE_ARG_MIN))
    return root * M3S_PER_LPM, np.where(open_, k.kqb1 / PA_PER_BAR * M3S_PER_LPM / (2.0 * slope_root), 0.0)


@dataclass
class BatchState:
    """The plant state over the columns (plant_model's y, one array per entry)."""

    x: np.ndarray
    v: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    p_l: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray


class BatchedPlant:
    """PlantModel in mode 1 over columns; `step(u, h)` advances all of them."""

    def __init__(self, prms: Sequence[RigParams]):
        for p in prms:
            p.check()
        self.k = k = ParamArrays(prms)
        self.n = len(prms)
        self._any_coulomb = bool(k.coulomb.any())
        self._jvv_const = -k.Dv / k.m
        self._jva, self._jvb, self._jvl = k.A1 / k.m, -k.A2 / k.m, -k.A1 / k.m
        self._jll = -1.0 / k.tau_load
        self._no_contact = (np.zeros(self.n, bool), np.zeros(self.n, bool))
        self._free_a = None
        # the free path's chamber constants, A and B side by side
        self._v0 = np.array([k.V10, k.V20])
        self._areas = np.array([k.A1, -k.A2])
        self._inv_po = 1.0 / np.array([k.Po, k.Po])
        self._kair_eo2 = np.array([k.kair_eo, k.kair_eo])
        self._kair2 = np.array([k.kair, k.kair])
        self._eo2 = np.array([k.Eo, k.Eo])
        self._jvp = np.array([k.A1 / k.m, -k.A2 / k.m])
        cm = k.coulomb.astype(float)
        self._inv_vc, self._neg_inv_m = 1.0 / k.v_coulomb, -1.0 / k.m
        self._fc_coulomb, self._fc_constant = k.fc * cm, k.fc * (1.0 - cm)
        self._fc_slope = k.fc / k.v_coulomb * cm
        # _rare's thresholds: x, p_A, p_B, alpha from below; x, p_A, alpha from above
        self._low = np.array([np.zeros(self.n), k.p_floor, k.Po, -k.alpha_max])
        self._high = np.array([k.stroke, k.p_relief, k.alpha_max])

    def rest(self, x: np.ndarray, p_l: np.ndarray, p_b: np.ndarray) -> None:
        """plant_model.rest_state in mode 1 (load in chamber A) and the load setpoint p_l."""
        k = self.k
        friction = np.where(k.coulomb, 0.0, k.fc)
        p_a = (p_b * k.A2 + friction + p_l * k.A1) / k.A1
        z = np.zeros(self.n)
        self.y = np.array([np.asarray(x, float) + z, z, np.maximum(p_a, k.p_floor),
                           np.asarray(p_b, float) + z, np.asarray(p_l, float) + z, z, z])
        self.p_l_setpoint = np.asarray(p_l, float) + z

    def state(self) -> BatchState:
        return BatchState(*self.y)

    def _friction(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.k
        t = np.tanh(v / k.v_coulomb)
        return (np.where(k.coulomb, k.fc * t, k.fc),
                np.where(k.coulomb, k.fc / k.v_coulomb * (1.0 - t * t), 0.0))

    def _contacts(self, y, u) -> tuple[np.ndarray, np.ndarray]:
        k = self.k
        x, v, pa, pb, pl, al, va = y
        f = pa * k.A1 - pb * k.A2 - k.Dv * v - self._friction(v)[0] - k.A1 * pl
        low = (x <= 0.0) & (v <= 0.0)
        high = (x >= k.stroke) & (v >= 0.0)
        piston = (low & (f <= 0.0)) | (high & (f >= 0.0))
        acc = k.p1 * al + k.p2 * va - k.p1 * k.kpu * u
        top = (al >= k.alpha_max) & (va >= 0.0)
        bottom = (al <= -k.alpha_max) & (va <= 0.0)
        pump = (top & (acc >= 0.0)) | (bottom & (acc <= 0.0))
        return piston, pump

    def _evaluate(self, y, u, piston, pump, want_jac: bool):
        k = self.k
        x, v, pa, pb, pl, al, va = y
        fric, dfric = self._friction(v)
        free = ~piston
        v = np.where(piston, 0.0, v)
        dx = v
        dv = np.where(piston, 0.0, (pa * k.A1 - pb * k.A2 - k.Dv * v - fric - k.A1 * pl) / k.m)
        # chamber A on the pump (with its relief)
        vol_a = k.V10 + k.A1 * x
        pe = np.maximum(pa, k.p_floor)
        e_a = k.Eo * (pe / k.Po + k.kair) / (pe / k.Po + k.kair_eo / pe)
        relief = pa > k.p_relief
        qa = k.KQ * al - np.where(relief, k.k_relief * (pa - k.p_relief), 0.0)
        net_a = qa - k.A1 * v
        c_a = e_a / vol_a
        dpa = c_a * net_a
        floor_a = (pa <= k.p_floor) & (dpa < 0.0)
        dpa = np.where(floor_a, 0.0, dpa)
        # chamber B to tank (valve eq. 9 and the anti-cavitation check)
        vol_b = k.V20 - k.A2 * x
        pe = np.maximum(pb, k.p_floor)
        e_b = k.Eo * (pe / k.Po + k.kair) / (pe / k.Po + k.kair_eo / pe)
        q, dq = _valve_outflow_and_slope(pb, k)
        suction = pb < k.Po
        qb = -q + np.where(suction, k.k_suction * (k.Po - pb), 0.0)
        net_b = qb + k.A2 * v
        c_b = e_b / vol_b
        dpb = c_b * net_b
        floor_b = (pb <= k.p_floor) & (dpb < 0.0)
        dpb = np.where(floor_b, 0.0, dpb)
        dpl = (self.p_l_setpoint - pl) / k.tau_load
        dal = np.where(pump, 0.0, va)
        dva = np.where(pump, 0.0, k.p1 * al + k.p2 * va - k.p1kpu * u)
        f = (dx, dv, dpa, dpb, dpl, dal, dva)
        if not want_jac:
            return f, None
        one = free.astype(float)
        jxv = one
        jvv = -(k.Dv + dfric) / k.m * one
        jva, jvb, jvl = k.A1 / k.m * one, -k.A2 / k.m * one, -k.A1 / k.m * one
        ka = (~floor_a).astype(float)
        jax = -c_a * k.A1 / vol_a * net_a * ka
        jav = -c_a * k.A1 * ka * one
        dqa_dp = np.where(relief, -k.k_relief, 0.0)
        jaa = (bulk_modulus_slope(pa, k) / vol_a * net_a + c_a * dqa_dp) * ka
        jaal = c_a * k.KQ * ka
        kb = (~floor_b).astype(float)
        dqb_dp = -dq - np.where(suction, k.k_suction, 0.0)
        jbx = c_b * k.A2 / vol_b * net_b * kb
        jbv = c_b * k.A2 * kb * one
        jbb = (bulk_modulus_slope(pb, k) / vol_b * net_b + c_b * dqb_dp) * kb
        jbal = 0.0
        kp = (~pump).astype(float)
        return f, (jxv, jvv, jva, jvb, jvl, jax, jav, jaa, jaal, jbx, jbv, jbb, jbal,
                   -1.0 / k.tau_load, kp, k.p1 * kp, k.p2 * kp)

    # the general path's linear solve is PlantModel._solve itself: its arithmetic takes arrays
    _solve = staticmethod(PlantModel._solve)

    def _rare(self, y: np.ndarray) -> bool:
        """Whether any column of state y (7, columns) is at or near a limit, where the general
        path's masks are needed: an end stop, the swashplate limit, a chamber at its floor or
        below tank pressure (suction), the relief. Conservative (<= and >=): the general path is
        right everywhere, the free one only away from the limits."""
        return bool((y[_LOW_ROWS] <= self._low).any() or (y[_HIGH_ROWS] >= self._high).any())

    def _evaluate_free(self, y, u, want_jac: bool):
        """_evaluate with every column away from the limits (no contact, floor, relief or
        suction): the same expressions without the masks, chambers A and B side by side as
        (2, columns) arrays (half the numpy calls). Returns (dy as a (7, columns) array, the
        Jacobian's pieces for _solve_free)."""
        k = self.k
        x, v, pl, al, va = y[0], y[1], y[4], y[5], y[6]
        pres = y[2:4]
        if self._any_coulomb:
            t = np.tanh(v * self._inv_vc)
            fric = self._fc_coulomb * t + self._fc_constant
        else:
            fric = k.fc
        dv = (pres[0] * k.A1 - pres[1] * k.A2 - k.Dv * v - fric - k.A1 * pl) / k.m
        vol = self._v0 + self._areas * x                 # (V10 + A1 x, V20 - A2 x)
        r = pres * self._inv_po
        kp = self._kair_eo2 / pres
        den = r + kp
        num = r + self._kair2
        c = self._eo2 * num / den / vol                  # E(p) / V per chamber
        arg = k.kqb1 * (pres[1] - k.Po) * (1.0 / PA_PER_BAR) + k.kqb2
        root = np.sqrt(np.maximum(arg, 0.0))
        net = np.array((k.KQ * al, -root * M3S_PER_LPM)) - self._areas * v
        dy = np.array((v, dv, *(c * net), (self.p_l_setpoint - pl) / k.tau_load, va,
                       k.p1 * al + k.p2 * va - k.p1kpu * u))
        if not want_jac:
            return dy, None
        if self._any_coulomb:
            jvv = (k.Dv + self._fc_slope * (1.0 - t * t)) * self._neg_inv_m
        else:
            jvv = self._jvv_const
        slope = self._eo2 * (den * self._inv_po - num * (self._inv_po - kp / pres)) / (den * den)
        dq = np.where(arg > 0.0, k.kqb1 / PA_PER_BAR * M3S_PER_LPM
                      / (2.0 * np.where(arg > VALVE_ARG_MIN, root, np.sqrt(VALVE_ARG_MIN))), 0.0)
        j_px = -c * self._areas / vol * net              # (jax, jbx)
        j_pv = -c * self._areas                          # (jav, jbv)
        j_pp = slope / vol * net
        j_pp[1] -= c[1] * dq                             # (jaa, jbb)
        return dy, (jvv, j_px, j_pv, j_pp, c[0] * k.KQ)

    def _solve_free(self, j, a, r):
        """_solve with the free path's Jacobian: its constant entries (jxv = 1, jbal = 0, the
        pump block, p_L's, the v row's pressure terms) folded in, chambers A and B side by side.
        `r` is a (7, columns) array; returns one."""
        jvv, j_px, j_pv, j_pp, jaal = j
        k = self.k
        if self._free_a != a:
            self._free_a = a
            self._det = (1.0 - a * k.p2) - a * a * k.p1
            self._one_a_p2 = 1.0 - a * k.p2
            self._a_p1 = a * k.p1
            self._pl_den = 1.0 - a * self._jll
            self._a_jvp = a * self._jvp
            self._a_jvl = a * self._jvl
        r_x, r_v, r_l, r_al, r_va = r[0], r[1], r[4], r[5], r[6]
        d_al = (r_al * self._one_a_p2 + a * r_va) / self._det
        d_va = (r_va + self._a_p1 * r_al) / self._det
        d_pl = r_l / self._pl_den
        rp = r[2:4] + a * (j_px * r_x)
        rp[0] += a * jaal * d_al
        cp = a * (j_pv + a * j_px)
        dp = 1.0 - a * j_pp
        wr = self._a_jvp * rp / dp
        wc = self._a_jvp * cp / dp
        d_v = (r_v + self._a_jvl * d_pl + wr[0] + wr[1]) / (1.0 - a * jvv - wc[0] - wc[1])
        d_p = (rp + cp * d_v) / dp
        return np.array((r_x + a * d_v, d_v, d_p[0], d_p[1], d_pl, d_al, d_va))

    def step(self, u: np.ndarray, h: float) -> None:
        """Advance every column by h [s] with its pump voltage u [V] held (PlantModel.step)."""
        if not self._rare(self.y):
            return self._step_free(u, h)
        y0 = list(self.y)
        piston, pump = self._contacts(y0, u)
        y0[1] = np.where(piston, 0.0, y0[1])
        y0[6] = np.where(pump, 0.0, y0[6])
        f0, j = self._evaluate(y0, u, piston, pump, True)
        a = GAMMA * h
        k1 = self._solve(j, a, f0)
        y1 = [yi + h * ki for yi, ki in zip(y0, k1)]
        f1, _ = self._evaluate(y1, u, piston, pump, False)
        k2 = self._solve(j, a, [fi - 2.0 * ki for fi, ki in zip(f1, k1)])
        h1, h2 = 1.5 * h, 0.5 * h
        y = [yi + h1 * k1i + h2 * k2i for yi, k1i, k2i in zip(y0, k1, k2)]
        self._apply_limits(y)
        self.y = np.array(y)

    def _step_free(self, u: np.ndarray, h: float) -> None:
        """`step` where no column is near a limit at the step's start (contacts frozen free), on
        the state as one (7, columns) array; the limits still apply at its end."""
        y0 = self.y
        f0, j = self._evaluate_free(y0, u, True)
        a = GAMMA * h
        k1 = self._solve_free(j, a, f0)
        y1 = y0 + h * k1
        f1 = (self._evaluate_free(y1, u, False)[0] if not self._rare(y1) else
              np.array(self._evaluate(list(y1), u, *self._no_contact, False)[0]))
        k2 = self._solve_free(j, a, f1 - 2.0 * k1)
        y = y0 + (1.5 * h) * k1 + (0.5 * h) * k2
        if self._rare(y):
            y = list(y)
            self._apply_limits(y)
            y = np.array(y)
        self.y = y

    def _apply_limits(self, y) -> None:
        k = self.k
        below, above = y[0] < 0.0, y[0] > k.stroke
        y[1] = np.where(below, np.maximum(y[1], 0.0), np.where(above, np.minimum(y[1], 0.0), y[1]))
        y[0] = np.clip(y[0], 0.0, k.stroke)
        top, bottom = y[5] > k.alpha_max, y[5] < -k.alpha_max
        y[6] = np.where(top, np.minimum(y[6], 0.0), np.where(bottom, np.maximum(y[6], 0.0), y[6]))
        y[5] = np.clip(y[5], -k.alpha_max, k.alpha_max)
        for i in (2, 3, 4):
            y[i] = np.maximum(y[i], k.p_floor)
