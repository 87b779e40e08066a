"""Fifth-order backstepping position control of the rig (seed 000 §4.2, eq. 44-51), SI units.

Plant in the controller's coordinates (mode 1: pump -> chamber A, chamber B -> tank):
    x1 = x_c,  x2 = v_c,  x3 = F_HY = p_A A1 - p_B A2,  x4 = alpha,  x5 = alpha'
    x1' = x2
    x2' = (x3 - Dv x2 - F_fric - F_L) / m,               F_L = p_L A1 (measured load pressure)
    x3' = f(x1, x2, p_A, p_B) + g(x1, p_A) x4             (eq. 24/44c)
          g = E(p_A) A1 K_Q / (V10 + A1 x1)
          f = -E(p_A) A1^2 x2 / (V10 + A1 x1) - E(p_B) A2 (A2 x2 - Q_B(p_B)) / (V20 - A2 x1)
    x4' = x5
    x5' = p1 x4 + p2 x5 + p3 u,  p3 = -p1 kpu             (eq. 44e form)
f and g use the same RigParams and the same E(p) (eq. 7) and Q_B (eq. 9) as the plant; since f
needs p_A and p_B separately, the "5-state" form is really sixth order (rig.md §7).

Design (errors e_i = x_i - x_id, Lyapunov functions V_i = V_{i-1} + rho_i e_i^2 / 2):
    x2d = x1d' - k1 e1                                   => V1' = -rho1 k1 e1^2 + rho1 e1 e2
    x2d' = x1d'' - k1 (x2 - x1d')                        (analytic, eq. 45)

    x3d, which the manual leaves to derive. V2' = rho1 e1 e1' + rho2 e2 e2' with
        e1' = e2 - k1 e1,   e2' = (e3 + x3d - Dv x2 - F_fric - F_L) / m - x2d', so
        V2' = -rho1 k1 e1^2 + rho1 e1 e2 + rho2 e2 [(x3d - Dv x2 - F_fric - F_L)/m - x2d']
              + (rho2/m) e2 e3.
    Choosing the bracket equal to -k2 e2 - (rho1/rho2) e1 cancels the cross term rho1 e1 e2:
        x3d = Dv x2 + F_fric + F_L + m (x2d' - k2 e2 - (rho1/rho2) e1)
        V2' = -rho1 k1 e1^2 - rho2 k2 e2^2 + (rho2/m) e2 e3             (as eq. 46 requires)

    x4d = [-f + x3d' - rho2/(rho3 m) e2 - k3 e3] / g      => V3' = ... - k3 rho3 e3^2 + g rho3 e3 e4
    x5d = x4d' - (rho3/rho4) g e3 - k4 e4                 => V4' = ... - k4 rho4 e4^2 + rho4 e4 e5
    u   = [-p1 x4 - p2 x5 + x5d' - (rho4/rho5) e4 - k5 e5] / p3
                                                          => V5' = -sum k_i rho_i e_i^2  (eq. 49)
    With the force terms adapted online (adaptation.py), Dv x2 + F_fric is theta_hat^T phi =
    Dv_hat x2 + fc_hat sigma + f0_hat, identified from the force residual r = x3 - F_L -
    theta_hat^T phi by theta_hat' = Gamma phi r (derived there, with why not -Gamma phi e2). Without adaptation theta_hat is the
    model's (adaptation.model_estimates), so the law is the one above. The friction's smooth
    sign sigma = tanh(v_s / v_coulomb) follows the reference velocity x_d' or the estimated x2
    (`friction_sign`); the motion observer uses the same force terms.

x3d', x4d', x5d' are numerical: backward difference + first-order low-pass (eq. 50-51), one filter
constant each. Table 14's beta_i are the ratios rho_i / rho_(i+1) (rig.md §7).

Measured inputs are what a real rig has: encoder position, p_A, p_B (or its eq. 9 estimate),
p_L and z_act. Velocity and alpha' come from the observers of `estimators`. The output is the
pump valve voltage, saturated to +-u_max. Guards: g is kept above its value for oil at
atmospheric pressure in the full chamber; a non-finite state or output gives 0 V and a fault, and
the observers restart. Samples lost in between (a stamp more than one period after the last) are
bridged -- observers and derivatives run over the real interval; after a gap longer than
`max_gap` periods, or a measured position farther than `max_jump` plus the rig's full speed from
the estimate (a reset rig, an encoder glitch), everything restarts from the new sample. Gain changes ramp linearly over
`ramp_s`, so the output does not jump.
No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Optional

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import NS_PER_S
from hyd_plant_sim.hydraulics import bulk_modulus, valve_outflow
from hyd_plant_sim.rig_params import RigParams

from hyd_backstepping.control.adaptation import (SIGN_SOURCES, Adaptation, AdaptationSettings,
                                                  model_estimates)
from hyd_backstepping.control.estimators import DerivativeFilter, MotionObserver, PumpObserver, chamber_b_pressure
from hyd_backstepping.reference.trajectories import RefPoint


PA_RATE_K = 50.0
"""1/s: eq. (51) constant of the p_A' the flow estimate uses (pressure noise, 0.1 bar per sample,
is 1.4e7 Pa/s raw; a = 0.05 passes a sixth of it)."""


@dataclass(frozen=True)
class BacksteppingGains:
    """Design gains k_i [1/s], Lyapunov weights rho_i [-], eq. (51) filter constants kf_i [1/s]."""

    k1: float
    k2: float
    k3: float
    k4: float
    k5: float
    rho1: float
    rho2: float
    rho3: float
    rho4: float
    rho5: float
    kf3: float  # low-pass of x3d'
    kf4: float  # low-pass of x4d'
    kf5: float  # low-pass of x5d'

    def blend(self, other: "BacksteppingGains", w: float) -> "BacksteppingGains":
        """(1 - w) self + w other, field by field."""
        return BacksteppingGains(**{f.name: (1.0 - w) * getattr(self, f.name) + w * getattr(other, f.name)
                                    for f in fields(self)})


GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in fields(BacksteppingGains))


@dataclass(frozen=True)
class ObserverSettings:
    velocity_source: str = "force"      # "force" or "derivative" (see estimators)
    bandwidth: float = 20.0             # rad/s, motion observer: position correction pole
    bias_bandwidth: float = 20.0        # rad/s, motion observer: velocity bias pole (0: none)
    derivative_k: float = 200.0         # 1/s, eq. (51) constant of the "derivative" source
    alpha_noise: float = 5e-6           # m, z_act noise the pump observer expects
    input_noise: float = 0.2            # V, pump input uncertainty the pump observer expects
    p_b_source: str = "measured"        # "measured" (sensor; falls back to the model if absent) or "model"


@dataclass(frozen=True)
class ControlOutput:
    """One control step's result. `u` is what to send; `fault` is '' when all is well."""

    u: float
    fault: str
    saturated: bool
    x_hat: float
    v_hat: float
    error: float  # x_hat - x_d [m]


class BacksteppingController:
    """The control law of the module docstring with its observers and derivative filters."""

    def __init__(self, prm: RigParams, gains: BacksteppingGains, period: float,
                 observer: ObserverSettings = ObserverSettings(), max_gap: int = 20,
                 max_jump: float = 1e-3, adaptation: AdaptationSettings = AdaptationSettings(),
                 friction_sign: str = "reference", lumped_force: float = 0.0):
        if friction_sign not in SIGN_SOURCES:
            raise ValueError(f"friction_sign must be one of {SIGN_SOURCES}, got {friction_sign!r}")
        self.prm = prm
        self.friction_sign = friction_sign
        self.adapt = Adaptation(prm, model_estimates(prm, lumped_force), adaptation)
        self.dpa = DerivativeFilter(PA_RATE_K, period)  # p_A' for the flow estimate
        self.period = period
        self.period_ns = int(round(period * NS_PER_S))
        self.max_gap = max_gap
        self.max_jump = max_jump
        self.restarts = 0
        self.obs_cfg = observer
        self.motion = MotionObserver(prm, period, observer.velocity_source, observer.bandwidth,
                                     observer.bias_bandwidth, observer.derivative_k)
        self.pump = PumpObserver(prm, period, observer.alpha_noise, observer.input_noise)
        self.d3 = DerivativeFilter(gains.kf3, period)
        self.d4 = DerivativeFilter(gains.kf4, period)
        self.d5 = DerivativeFilter(gains.kf5, period)
        self.gains = gains
        self._ramp_from: Optional[BacksteppingGains] = None
        self._ramp_to = gains
        self._ramp_steps = 0
        self._ramp_i = 0
        self.g_min = bulk_modulus(prm.Po, prm) * prm.A1 * prm.KQ / (prm.V10 + prm.A1 * prm.stroke)
        self.u = 0.0
        self.reset()

    # ----------------------------------------------------------------- configuration
    def reset(self) -> None:
        """Forget all history (observers, filters, last output): the next sample starts afresh.
        The force estimates are kept (the last good ones: a non-finite step never reaches them)."""
        self.motion.reset()
        self.pump.reset()
        for d in (self.d3, self.d4, self.d5, self.dpa):
            d.reset()
        self.adapt.restart_signals()
        self.u = 0.0
        self._last_stamp: Optional[int] = None

    def set_gains(self, gains: BacksteppingGains, ramp_s: float = 0.0) -> None:
        """Move to new gains linearly over `ramp_s` seconds (0: at the next sample)."""
        self._ramp_from = self.gains
        self._ramp_to = gains
        self._ramp_steps = max(int(round(ramp_s / self.period)), 1)
        self._ramp_i = 0

    def _advance_gains(self) -> None:
        if self._ramp_from is None:
            return
        self._ramp_i += 1
        w = min(self._ramp_i / self._ramp_steps, 1.0)
        self.gains = self._ramp_from.blend(self._ramp_to, w) if w < 1.0 else self._ramp_to
        for d, k in ((self.d3, self.gains.kf3), (self.d4, self.gains.kf4), (self.d5, self.gains.kf5)):
            d.set_constant(k)
        if w >= 1.0:
            self._ramp_from = None

    # ----------------------------------------------------------------- the law
    def update(self, s: MeasuredSample, ref: RefPoint) -> ControlOutput:
        """Control output for sample `s` and reference (x_d, x_d', x_d'', x_d''') at its stamp."""
        self._advance_gains()
        prm, g_ = self.prm, self.gains
        n = 1
        if self._last_stamp is not None:
            n = max(int(round((s.stamp_ns - self._last_stamp) / self.period_ns)), 1)
            jump = self.motion.x is not None and (
                abs(s.x - self.motion.x) > self.max_jump + prm.max_speed * n * self.period)
            if n > self.max_gap or jump:
                self.reset()  # too long without samples, or not the same motion: start afresh
                self.restarts += 1
                n = 1
        self._last_stamp = s.stamp_ns
        xd, vd, ad, _jd = ref
        p_b_meas = s.p_b if self.obs_cfg.p_b_source == "measured" else None
        p_b = p_b_meas if p_b_meas is not None else chamber_b_pressure(prm, self.motion.v)
        est = self.adapt.estimates
        x1, x2 = self.motion.update(s.x, s.p_a, p_b, s.p_l, n, est)
        x4, x5 = self.pump.update(s.alpha, self.u, n)
        x3 = s.p_a * prm.A1 - p_b * prm.A2
        f_load = s.p_l * prm.A1
        sigma = math.tanh((vd if self.friction_sign == "reference" else x2) / prm.v_coulomb)

        e1, e2, x3d = force_demand(prm, g_, x1, x2, (xd, vd, ad), est.friction(sigma), f_load,
                                   est.dv)
        e3 = x3 - x3d
        x3d_dot = self.d3.update(x3d, n)

        vol_a = prm.V10 + prm.A1 * x1
        vol_b = prm.V20 - prm.A2 * x1
        e_a, e_b = bulk_modulus(s.p_a, prm), bulk_modulus(p_b, prm)
        g = max(e_a * prm.A1 * prm.KQ * est.kq / vol_a, self.g_min)
        f = (-e_a * prm.A1 * prm.A1 * x2 / vol_a
             - e_b * prm.A2 * (prm.A2 * x2 - valve_outflow(p_b, prm)) / vol_b)
        x4d = (-f + x3d_dot - g_.rho2 / (g_.rho3 * prm.m) * e2 - g_.k3 * e3) / g
        e4 = x4 - x4d
        x4d_dot = self.d4.update(x4d, n)
        x5d = x4d_dot - g_.rho3 / g_.rho4 * g * e3 - g_.k4 * e4
        e5 = x5 - x5d
        x5d_dot = self.d5.update(x5d, n)
        p3 = -prm.p1 * prm.kpu
        u = (-prm.p1 * x4 - prm.p2 * x5 + x5d_dot - g_.rho4 / g_.rho5 * e4 - g_.k5 * e5) / p3

        if not math.isfinite(u) or not math.isfinite(x1) or not math.isfinite(x2):
            self.reset()
            return ControlOutput(0.0, "non-finite state or output: 0 V, observers restarted",
                                 False, x1, x2, e1 if math.isfinite(e1) else math.nan)
        saturated = abs(u) > prm.u_max
        self.u = max(-prm.u_max, min(prm.u_max, u))
        flow = prm.A1 * x2 + vol_a / e_a * self.dpa.update(s.p_a, n)
        self.adapt.update(x2, sigma, x3 - f_load, x4, flow, s.p_a, n * self.period, saturated, e1, vd)
        return ControlOutput(self.u, "", saturated, x1, x2, e1)


def force_demand(prm: RigParams, g: BacksteppingGains, x1: float, x2: float,
                 ref: tuple[float, float, float], fric: float, f_load: float,
                 dv: float | None = None) -> tuple[float, float, float]:
    """(e1, e2, x3d) of steps 1-2 (module docstring): the force F_HY [N] that makes
    V2' = -rho1 k1 e1^2 - rho2 k2 e2^2 + (rho2/m) e2 e3. `fric` [N] is the friction without
    its viscous part, `dv` [N s/m] the viscous coefficient (default the model's)."""
    xd, vd, ad = ref
    e1 = x1 - xd
    x2d = vd - g.k1 * e1
    e2 = x2 - x2d
    x2d_dot = ad - g.k1 * (x2 - vd)
    x3d = (prm.Dv if dv is None else dv) * x2 + fric + f_load + prm.m * (x2d_dot - g.k2 * e2 - g.rho1 / g.rho2 * e1)
    return e1, e2, x3d


def gains_from_mapping(values, prefix: str = "gains.") -> BacksteppingGains:
    """Gains from flat parameters `<prefix>k1` ... `<prefix>kf5`."""
    return BacksteppingGains(**{n: float(values[prefix + n]) for n in GAIN_NAMES})
