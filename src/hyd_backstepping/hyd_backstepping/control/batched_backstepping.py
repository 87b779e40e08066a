"""BacksteppingController over columns of numpy arrays: one controller per column, all on the same
model and gains, each with its own adaptation settings (on or off) and estimates. SI units; no
rclpy import.

For the batched robustness runs (experiments/batched_loop.py): the same law, observers
("force" velocity source, measured p_B), derivative filters and adaptation as backstepping.py,
estimators.py and adaptation.py, line for line over arrays. Not covered (the batched runs have
no need): gain ramps, lost samples and the restart on a gap or a jump (`restart` starts the
observers afresh at a trajectory's start instead, as the one-by-one controller's jump detection
does there). A non-finite output gives 0 V and counts a fault in that column.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from hyd_plant_sim.batched_plant import bulk_modulus, valve_outflow  # RigParams serves as their parameters
from hyd_plant_sim.rig_params import RigParams

from hyd_backstepping.control.adaptation import RELIEF_MARGIN, RESIDUAL_K, AdaptationSettings, ESTIMATE_NAMES, Estimates
from hyd_backstepping.control.backstepping import PA_RATE_K, BacksteppingController, BacksteppingGains, ObserverSettings


class _Filter:
    """DerivativeFilter over columns."""

    def __init__(self, k_f: float, period: float, n: int):
        self.period = period
        self.a = min(max(k_f * period, 0.0), 1.0)
        self.n = n
        self.restart()

    def restart(self) -> None:
        self.prev = None
        self.value = np.zeros(self.n)

    def update(self, s: np.ndarray) -> np.ndarray:
        if self.prev is None:
            self.prev = s
            return self.value
        d = (s - self.prev) / (self.period * 1)
        self.prev = s
        self.value = d + (1.0 - self.a) * (self.value - d)
        return self.value


class BatchedBackstepping:
    """The law of backstepping.py for `n` columns (see the module docstring)."""

    def __init__(self, prm: RigParams, gains: BacksteppingGains, period: float,
                 observer: ObserverSettings, adaptation: Sequence[AdaptationSettings],
                 friction_sign: str = "reference"):
        if observer.velocity_source != "force" or observer.p_b_source != "measured":
            raise ValueError("the batched law has the 'force' velocity source and measured p_B")
        self.n = n = len(adaptation)
        # the scalar controller's constants (observer gains, pump filter, g_min), computed once
        ref = BacksteppingController(prm, gains, period, observer)
        self.prm, self.g, self.period = prm, gains, period
        self.l1, self.l2 = ref.motion.l1, ref.motion.l2
        self.phi, self.gamma, self.gain = ref.pump.phi, ref.pump.gamma, ref.pump.gain
        self.g_min = ref.g_min
        self.gamma_col, self.gain_col = self.gamma[:, None], self.gain[:, None]
        self.inv_vc, self.half_t = 1.0 / prm.v_coulomb, 0.5 * period
        self.r12 = gains.rho1 / gains.rho2
        self.res_a = min(RESIDUAL_K * period, 1.0)
        self.a1kq, self.neg_a1a1 = prm.A1 * prm.KQ, -prm.A1 * prm.A1
        self.reference_sign = friction_sign == "reference"
        f = lambda name: np.array([getattr(a, name) for a in adaptation], dtype=float)  # noqa: E731
        self.enabled = np.array([a.enabled for a in adaptation])
        # the estimates as one (4, n) array, rows in ESTIMATE_NAMES order (dv, fc, f0, kq)
        self.rates = np.array([f(r) for r in ("rate_dv", "rate_fc", "rate_f0", "rate_kq")])
        self.lo = np.array([f(f"{n_}_min") for n_ in ESTIMATE_NAMES])
        self.hi = np.array([f(f"{n_}_max") for n_ in ESTIMATE_NAMES])
        self.rest_band, self.rest_speed = f("rest_band"), f("rest_speed")
        self.dead_zone = f("dead_zone")
        init = ref.adapt.initial
        start = np.array([[getattr(init, n_)] for n_ in ESTIMATE_NAMES]) + np.zeros((1, n))
        self.est = np.minimum(np.maximum(start, self.lo), self.hi)
        self.d3, self.d4, self.d5 = (_Filter(k, period, n) for k in (gains.kf3, gains.kf4, gains.kf5))
        self.dpa = _Filter(PA_RATE_K, period, n)
        self.q_n = prm.KQ * prm.alpha_max
        self.faults = np.zeros(n, dtype=int)
        self.updates = np.zeros(n, dtype=int)
        self.restart()

    def subset(self, keep: np.ndarray) -> "BatchedBackstepping":
        """The controllers of the columns `keep` (a boolean mask) alone, estimates and counts
        kept (restart them before a run)."""
        out = object.__new__(BatchedBackstepping)
        out.__dict__.update(self.__dict__)
        out.n = int(keep.sum())
        out.enabled = self.enabled[keep]
        out.rates, out.lo, out.hi, out.est = (a[:, keep] for a in (self.rates, self.lo, self.hi, self.est))
        out.rest_band, out.rest_speed = self.rest_band[keep], self.rest_speed[keep]
        out.dead_zone = self.dead_zone[keep]
        out.faults, out.updates = self.faults[keep].copy(), self.updates[keep].copy()
        out.d3, out.d4, out.d5, out.dpa = (_Filter(0.0, self.period, out.n) for _ in range(4))
        for new, old in zip((out.d3, out.d4, out.d5, out.dpa), (self.d3, self.d4, self.d5, self.dpa)):
            new.a = old.a
        out.restart()
        return out

    def restart(self) -> None:
        """Observers, filters and the held output afresh (estimates kept): a new run's start."""
        n = self.n
        self.x = None
        self.v = np.zeros(n)
        self.bias = np.zeros(n)
        self.pump_state = None
        for d in (self.d3, self.d4, self.d5, self.dpa):
            d.restart()
        self.u = np.zeros(n)
        self.filtered = None   # (r, v, sigma) low-passed (adaptation.RESIDUAL_K)

    def estimates(self, j: int) -> Estimates:
        return Estimates(*(float(v) for v in self.est[:, j]))

    def update(self, s, ref: np.ndarray) -> np.ndarray:
        """Pump voltages [V] for the batched sample `s` and references (4, n) or (4,)."""
        prm, g_ = self.prm, self.g
        xd, vd, ad = ref[0], ref[1], ref[2]
        dv_hat, fc_hat, f0_hat, kq_hat = self.est
        p_b = s.p_b
        x3 = s.p_a * prm.A1 - p_b * prm.A2
        f_load = s.p_l * prm.A1
        # motion observer, force velocity source (estimators.MotionObserver / force_velocity)
        v_f = (x3 - (fc_hat * np.tanh(self.v * self.inv_vc) + f0_hat) - f_load) / dv_hat
        if self.x is None:
            self.x, self.v, self.bias = s.x.copy(), v_f, np.zeros(self.n)
        else:
            x_pred = self.x + self.half_t * (self.v + v_f + self.bias)
            resid = s.x - x_pred
            self.x = x_pred + self.l1 * resid
            self.bias = self.bias + self.l2 * resid
            self.v = v_f + self.bias
        x1, x2 = self.x, self.v
        # pump observer (estimators.PumpObserver), (alpha, alpha') as one (2, n) array
        if self.pump_state is None:
            self.pump_state = np.array((s.alpha, np.zeros(self.n)))
        else:
            pred = self.phi @ self.pump_state + self.gamma_col * self.u
            self.pump_state = pred + self.gain_col * (s.alpha - pred[0])
        x4, x5 = self.pump_state
        sigma = np.tanh((vd if self.reference_sign else x2) * self.inv_vc)
        # steps 1-2 (backstepping.force_demand)
        e1 = x1 - xd
        x2d = vd - g_.k1 * e1
        e2 = x2 - x2d
        x2d_dot = ad - g_.k1 * (x2 - vd)
        x3d = dv_hat * x2 + (fc_hat * sigma + f0_hat) + f_load + prm.m * (
            x2d_dot - g_.k2 * e2 - self.r12 * e1)
        e3 = x3 - x3d
        x3d_dot = self.d3.update(x3d)
        vol_a = prm.V10 + prm.A1 * x1
        vol_b = prm.V20 - prm.A2 * x1
        e_a, e_b = bulk_modulus(s.p_ab, prm)
        g = np.maximum(e_a * self.a1kq * kq_hat / vol_a, self.g_min)
        f = (e_a * self.neg_a1a1 * x2 / vol_a
             - e_b * prm.A2 * (prm.A2 * x2 - valve_outflow(p_b, prm)) / vol_b)
        x4d = (-f + x3d_dot - g_.rho2 / (g_.rho3 * prm.m) * e2 - g_.k3 * e3) / g
        e4 = x4 - x4d
        x4d_dot = self.d4.update(x4d)
        x5d = x4d_dot - g_.rho3 / g_.rho4 * g * e3 - g_.k4 * e4
        e5 = x5 - x5d
        x5d_dot = self.d5.update(x5d)
        p3 = -prm.p1 * prm.kpu
        u = (-prm.p1 * x4 - prm.p2 * x5 + x5d_dot - g_.rho4 / g_.rho5 * e4 - g_.k5 * e5) / p3
        bad = ~np.isfinite(u)
        self.faults += bad
        u = np.where(bad, 0.0, u)
        saturated = np.abs(u) > prm.u_max
        self.u = np.minimum(np.maximum(u, -prm.u_max), prm.u_max)
        # adaptation (adaptation.Adaptation.update)
        flow = prm.A1 * x2 + vol_a / e_a * self.dpa.update(s.p_a)
        learn = (self.enabled & ~saturated & ~bad
                 & ~((np.abs(vd) < self.rest_speed) & (np.abs(e1) <= self.rest_band)))
        self._adapt(learn, x3 - f_load, x2, sigma, x4, flow, s.p_a)
        return self.u

    def _adapt(self, learn, force, x2, sigma, x4, flow, p_a) -> None:
        """The identifier's step (adaptation.Adaptation.update) in the columns `learn`."""
        prm = self.prm
        dv_hat, fc_hat, f0_hat, kq_hat = self.est
        r = force - (dv_hat * x2 + fc_hat * sigma + f0_hat)
        if self.filtered is None:
            self.filtered = np.array((r, x2, sigma))
        else:
            self.filtered += self.res_a * (np.array((r, x2, sigma)) - self.filtered)
        if not learn.any():
            return
        dt = self.period
        rf, vf, sf = self.filtered
        k = (rf - np.minimum(np.maximum(rf, -self.dead_zone), self.dead_zone)) * dt
        phi_q = prm.KQ * x4 / self.q_n
        dkq = np.where(p_a < RELIEF_MARGIN * prm.p_relief,
                       phi_q * (flow / self.q_n - kq_hat * phi_q) * dt, 0.0)
        step = self.rates * np.array((vf * k, sf * k, k, dkq))
        new = np.minimum(np.maximum(self.est + step, self.lo), self.hi)
        self.est = np.where(learn, new, self.est)
        self.updates += learn

