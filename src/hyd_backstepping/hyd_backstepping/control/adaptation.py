"""Online estimates of the model terms the backstepping law assumes (issue 15), SI units.

The law's step 2 (backstepping.py) needs the force that viscous damping, friction and any other
slowly varying load take from the piston. The seed gives it as Dv x2 + fc; a real rig differs
from its datasheet. Here that force is linear in three unknown constants (and the pump's flow
gain, below, a fourth),
    F_m = theta^T phi,   theta = (Dv, fc, f0),   phi = (x2, sigma, 1),
with Dv [N s/m] the viscous coefficient, fc [N] the Coulomb friction that follows the velocity's
sign smoothly, sigma = tanh(v_s / v_coulomb) (v_s the reference or the estimated velocity:
SIGN_SOURCES, the controller's `friction.sign_source`), and f0 [N] a lumped constant force (the manual's eq. 21 constant fc, a load
offset, a pressure-sensor offset times an area...).

Why not the tracking-error law. Lyapunov-based adaptive backstepping puts the estimation error
into V2, V2a = V2 + (rho2/m) theta~^T Gamma^-1 theta~ / 2 (theta~ = theta - theta_hat), and the
choice theta_hat' = -Gamma phi e2 cancels the cross term. Its e2 = x2 - x2d needs the velocity
x2, and on this rig x2 is the motion observer's, which computes the velocity from the force
balance with these very estimates (estimators.force_velocity): a Dv_hat too small makes x2 too
large, e2 positive, and the law lowers Dv_hat further -- tried, it ran Dv_hat into its lower
bound on the nominal plant. So the estimates here come from an identifier beside the loop
(certainty equivalence, the modular design of adaptive control):

Update law (gradient identifier on the force residual). The piston's momentum balance,
m x2' = x3 - F_L - theta^T phi, has m x2' below 0.1 % of the forces here (m/Dv ~ 0.1 ms), so
the measured force x3 - F_L minus the modelled one is the residual
    r = x3 - F_L - theta_hat^T phi = theta~^T phi   (+ pressure noise, + m x2'),
a measurement of the estimation error along phi. (With the force velocity source the motion
observer's velocity bias b_hat gives the same number, r = -Dv_hat b_hat: the encoder measures it.)
The law is the gradient of r^2 / 2,
    theta_hat' = Gamma phi r,   Gamma = diag(rate_dv, rate_fc, rate_f0) > 0,
and with V = theta~^T Gamma^-1 theta~ / 2 (theta constant or slowly varying)
    V' = -theta~^T phi r = -(phi^T theta~)^2 <= 0 :
the estimates never move away from theta, and converge to it where phi is persistently exciting
(motion in both directions at more than one speed separates Dv, fc and f0). The noise is
averaged by the integration (its effect ~ Gamma times the noise variance). rate_fc and rate_f0
[1/s] are the inverse time constants of fc and f0 (|phi| = 1); rate_dv [s/m^2] times v^2 is
Dv's. The identifier must be slower than the observer whose x2 it uses (20 rad/s): time-scale
separation keeps the loop through force_velocity stable. The law uses theta_hat as if it were
theta (certainty equivalence); with theta_hat bounded and converging, the backstepping law's V
(steps 1-5) decreases as for known theta up to the force error theta~^T phi, which vanishes.

The pump's flow gain K_Q (its error is not a force: it acts in x3' = f + g x4, g ~ K_Q) is
identified the same way from chamber A's flow balance in mode 1, Q_A = K_Q alpha = A1 x2 +
(V_A / E(p_A)) p_A': with kq the factor on the model's K_Q,
    r_q = A1 x2 + (V_A / E(p_A)) p_A' - kq_hat K_Q x4,   kq_hat' = rate_kq (K_Q x4 / Q_N) (r_q / Q_N),
Q_N = K_Q alpha_max (full flow), the same gradient argument with V = (kq~)^2 / (2 rate_kq) and
phi_q = K_Q x4 / Q_N. p_A' is the eq. (50)-(51) derivative of the measured p_A; the law's g is
kq_hat times the model's. Frozen also while chamber A is near the relief pressure (flow lost there).

Dead zone (robust adaptive control): on a rig the model already fits, r is noise, and
integrating it moves the estimates a little and costs a few tenths of a micrometre. So r and its
regressors v, sigma pass a first-order low-pass (RESIDUAL_K; the filtered-regressor form
theta_hat' = Gamma phi_f (r_f - dz(r_f)) keeps r_f = theta~^T phi_f for slowly varying theta~),
and only the part of r_f beyond `dead_zone` [N] drives the law: V' = -theta~^T phi_f (r_f -
dz(r_f)) <= 0 still (same sign), and a force error inside it, ~ dead_zone / (m k1 k2) in
position, is left (250 N: 2 um).

Projection: each estimate is kept in [lo_i, hi_i] (physical bounds). For a box and a diagonal
Gamma, clipping after the step is the projection: it only removes an update that points out of
the box, where theta is not, so it cannot make theta~^T Gamma^-1 theta~ larger.

Freezing: the update stops (estimates held) whenever r does not measure the rig's force terms --
the output saturated (the pump is not where the law wants it; the force is not what the loop
balances), an all-stop, manual override or another mode than the
controller's (the pump does not follow this law), and while the reference rests and the position
error is within `rest_band` (an encoder step: there e2 is quantisation and noise, and integrating
it makes the estimates drift). The estimates survive a restart of the observers; a non-finite
input leaves them as they were. Discrete: theta_hat += Gamma phi r dt, dt the sample interval.
No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from hyd_plant_sim.rig_params import RigParams

SIGN_SOURCES = ("reference", "estimate")
"""Which velocity the friction's smooth sign follows: the reference's x_d' (noise-free, the
default, as the manual's feedforward) or the estimated x2 (follows the piston also when it lags)."""

ESTIMATE_NAMES = ("dv", "fc", "f0", "kq")
ESTIMATE_UNITS = {"dv": "N*s/m", "fc": "N", "f0": "N", "kq": "-"}


@dataclass(frozen=True)
class Estimates:
    """theta_hat: viscous coefficient dv [N s/m], sign-following Coulomb friction fc [N],
    lumped constant force f0 [N], and kq [-], the factor on the model's pump flow gain K_Q."""

    dv: float
    fc: float
    f0: float
    kq: float = 1.0

    def force(self, v: float, sigma: float) -> float:
        """theta^T phi [N] at velocity v [m/s] and friction sign sigma [-1..1]."""
        return self.dv * v + self.fc * sigma + self.f0

    def friction(self, sigma: float) -> float:
        """The friction forces without the viscous part, fc sigma + f0 [N]."""
        return self.fc * sigma + self.f0

    def finite(self) -> bool:
        return all(math.isfinite(getattr(self, n)) for n in ESTIMATE_NAMES)


def model_estimates(prm: RigParams, lumped_force: float = 0.0) -> Estimates:
    """The model's own terms as estimates: its constant fc (eq. 21, friction_model 'constant') is
    a lumped force, its 'coulomb' fc follows the sign; plus `lumped_force` [N]; kq 1."""
    if prm.friction_model == "coulomb":
        return Estimates(prm.Dv, prm.fc, lumped_force)
    return Estimates(prm.Dv, 0.0, prm.fc + lumped_force)


@dataclass(frozen=True)
class AdaptationSettings:
    """On/off, rates Gamma and projection bounds (config/controller.yaml `adaptation.*`).

    Rates: theta_hat_i' = rate_i phi_i r, so rate_fc, rate_f0 and rate_kq are in 1/s (inverse
    time constants at |phi| = 1), rate_dv in s/m^2 (times v^2: Dv's inverse time constant)."""

    enabled: bool = False
    rate_dv: float = 0.0
    rate_fc: float = 0.0
    rate_f0: float = 0.0
    rate_kq: float = 0.0
    dv_min: float = 0.0
    dv_max: float = math.inf
    fc_min: float = 0.0
    fc_max: float = math.inf
    f0_min: float = -math.inf
    f0_max: float = math.inf
    kq_min: float = 0.5
    kq_max: float = 1.5
    rest_band: float = 20e-6   # m: an encoder step
    rest_speed: float = 1e-5   # m/s: a reference slower than this rests
    dead_zone: float = 0.0     # N: a filtered force residual within this does not move theta_hat

    def clip(self, e: Estimates) -> Estimates:
        """The projection onto the bounds' box."""
        return Estimates(*(min(max(getattr(e, n), getattr(self, f"{n}_min")), getattr(self, f"{n}_max"))
                           for n in ESTIMATE_NAMES))

    def check(self) -> str:
        """'' or why these settings are refused."""
        for n in ESTIMATE_NAMES:
            lo, hi = getattr(self, f"{n}_min"), getattr(self, f"{n}_max")
            if not lo <= hi:
                return f"adaptation.{n}_min = {lo:g} exceeds adaptation.{n}_max = {hi:g}"
        for n in ("rate_dv", "rate_fc", "rate_f0", "rate_kq", "rest_band", "rest_speed", "dead_zone"):
            if not getattr(self, n) >= 0.0:
                return f"adaptation.{n} must be >= 0, got {getattr(self, n)!r}"
        return ""


RATE_NAMES = ("rate_dv", "rate_fc", "rate_f0", "rate_kq")


def settings_from_mapping(v: Mapping[str, Any], encoder_step: float,
                          prefix: str = "adaptation.") -> AdaptationSettings:
    """Settings from flat parameters `<prefix>enabled`, `<prefix>rate_dv` ..., `<prefix>kq_max`
    and `<prefix>rest_band_steps` (times `encoder_step` [m])."""
    bounds = {f"{n}_{end}": float(v[f"{prefix}{n}_{end}"])
              for n in ESTIMATE_NAMES for end in ("min", "max")}
    return AdaptationSettings(
        enabled=bool(v[f"{prefix}enabled"]), **{n: float(v[prefix + n]) for n in RATE_NAMES},
        **bounds, rest_band=float(v[f"{prefix}rest_band_steps"]) * encoder_step,
        dead_zone=float(v[f"{prefix}dead_zone"]))


FROZEN_OFF = "off"
FROZEN_SATURATED = "output saturated"
FROZEN_AT_REST = "at rest within an encoder step"
FROZEN_BAD_INPUT = "non-finite input"
RELIEF_MARGIN = 0.98
"""The flow estimate is frozen with p_A above this fraction of the relief pressure."""
RESIDUAL_K = 50.0
"""1/s: eq. (51) constant of the low-pass on the force residual and its regressors v, sigma (the
dead zone's filter: 0.1 bar of pressure noise, 470 N on r per sample, is 76 N behind it)."""


class Adaptation:
    """theta_hat and its update laws (module docstring). `hold` is set from outside: the reason
    the pump does not follow this law now ('' when it does: the node sets it from the selector)."""

    def __init__(self, prm: RigParams, initial: Estimates, settings: AdaptationSettings):
        self.settings = settings
        self.q_n = prm.KQ * prm.alpha_max
        self.kq_model = prm.KQ
        self.p_relief = prm.p_relief
        self.initial = settings.clip(initial)
        self.estimates = self.initial
        self.hold = ""
        self.frozen = FROZEN_OFF if not settings.enabled else ""
        self.updates = 0          # samples at which the estimates moved
        self.frozen_samples = 0   # samples at which adaptation was on but frozen
        self.restart_signals()

    def restart_signals(self) -> None:
        """Forget the filtered residual and regressors (a restart of the observers)."""
        self._filtered: tuple[float, float, float] | None = None   # (r, v, sigma) low-passed

    def configure(self, settings: AdaptationSettings) -> None:
        """New rates, bounds or on/off: the estimates are kept (clipped to the new bounds)."""
        self.settings = settings
        self.estimates = settings.clip(self.estimates)
        if not settings.enabled:
            self.frozen = FROZEN_OFF

    def restart(self, estimates: Estimates | None = None) -> None:
        """Start from `estimates` (default: the initial ones)."""
        self.estimates = self.settings.clip(estimates or self.initial)

    def freeze_reason(self, saturated: bool, e1: float, vd: float) -> str:
        """Why the estimates must not move at this sample ('' if they may)."""
        s = self.settings
        if not s.enabled:
            return FROZEN_OFF
        if self.hold:
            return self.hold
        if saturated:
            return FROZEN_SATURATED
        if abs(vd) < s.rest_speed and abs(e1) <= s.rest_band:
            return FROZEN_AT_REST
        return ""

    def update(self, v: float, sigma: float, force: float, alpha: float, flow: float, p_a: float,
               dt: float, saturated: bool, e1: float, vd: float) -> None:
        """One step over dt [s], projected: theta_hat' = Gamma phi r with phi = (v, sigma, 1) and
        r = `force` - theta_hat^T phi (`force` [N] the measured x3 - F_L), and kq_hat' from the
        flow residual `flow` - kq_hat K_Q `alpha` (`flow` [m^3/s] = A1 x2 + V_A/E p_A')."""
        why = self.freeze_reason(saturated, e1, vd)
        finite = all(map(math.isfinite, (v, sigma, force, alpha, flow, p_a)))
        s, e = self.settings, self.estimates
        if finite:
            r = force - e.force(v, sigma)
            if self._filtered is None:
                self._filtered = (r, v, sigma)
            else:
                a = min(RESIDUAL_K * dt, 1.0)
                rf, vf, sf = self._filtered
                self._filtered = (rf + a * (r - rf), vf + a * (v - vf), sf + a * (sigma - sf))
        elif not why:
            why = FROZEN_BAD_INPUT
        self.frozen = why
        if why:
            if why != FROZEN_OFF:
                self.frozen_samples += 1
            return
        rf, vf, sf = self._filtered
        # the dead zone, continuous at its edge: only the residual beyond it drives the law
        k = (rf - min(max(rf, -s.dead_zone), s.dead_zone)) * dt
        kq = e.kq
        if p_a < RELIEF_MARGIN * self.p_relief:
            phi_q = self.kq_model * alpha / self.q_n
            kq += s.rate_kq * phi_q * (flow / self.q_n - kq * phi_q) * dt
        self.estimates = s.clip(Estimates(e.dv + s.rate_dv * vf * k, e.fc + s.rate_fc * sf * k,
                                          e.f0 + s.rate_f0 * k, kq))
        self.updates += 1
