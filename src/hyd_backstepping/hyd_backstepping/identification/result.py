"""The identification result as a file: YAML written by the identification node, read by the PID
node (its Ziegler-Nichols gains) and by people; and its plot. No rclpy import.

Keys carry their SI units (`_s`, `_m`, `_v_per_m`, `_rad_s`); Ti = .inf means no integral action.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import yaml

from hyd_backstepping.identification.sweep import IdentificationSettings, PositionResult, SweepFits
from hyd_backstepping.identification.relay import ZIEGLER_NICHOLS, PidGains

FORMAT = "hyd-rig relay identification 1"


class ResultFileError(ValueError):
    """A result file that is missing, malformed, or lacks what was asked for."""


def to_dict(settings: IdentificationSettings, results: Sequence[PositionResult],
            fits: Optional[SweepFits], rig_time: float, state: str, reason: str = "") -> dict:
    def gains(g: PidGains) -> dict:
        return {"kp_v_per_m": g.kp, "ti_s": g.ti, "td_s": g.td}

    return {
        "format": FORMAT,
        "state": state,
        "reason": reason,
        "rig_time_s": float(rig_time),
        "settings": {
            "relay_amplitude_v": settings.amplitude, "relay_hysteresis_m": settings.hysteresis,
            "positions_m": [float(p) for p in settings.positions],
            "damping_position_unit_m": settings.damping_position_unit,
            "detector": {   # so that an offline re-run (hyd_bag relay) decides the same way
                "settle_cycles": settings.detector.settle_cycles,
                "stable_cycles": settings.detector.stable_cycles,
                "period_tolerance": settings.detector.period_tolerance,
                "amplitude_tolerance": settings.detector.amplitude_tolerance,
                "max_cycles": settings.detector.max_cycles,
                "max_time_s": settings.detector.max_time,
                "harmonics": settings.detector.harmonics,
                "encoder_step_m": settings.detector.encoder_step,
            },
        },
        "positions": [{
            "position_m": r.position, "t_crit_s": r.t_crit, "a_osc_m": r.a_osc,
            "center_m": r.limit_cycle.center,
            "window_s": [r.limit_cycle.t_start, r.limit_cycle.t_end],  # rig time of the fit
            "r_crit_v_per_m": r.r_crit, "xi": r.xi,
            "omega_crit_rad_s": r.omega_crit, "omega_osc_rad_s": 2.0 * math.pi / r.t_crit,
            "cycles": r.cycles_needed, "relay_time_s": r.relay_time,
            "position_time_s": r.position_time, "bias_v": r.bias,
            "ziegler_nichols": {k: gains(g) for k, g in r.gains.items()},
        } for r in results],
        "fits": None if fits is None else {
            "omega_crit_vs_x": [float(c) for c in fits.frequency],
            "omega_crit_rms_rad_s": fits.frequency_rms,
            "xi_vs_x": [float(c) for c in fits.damping],
            "xi_rms": fits.damping_rms,
            "note": "numpy.polyfit coefficients, highest power first, x in m",
        },
    }


def write(path: Path, data: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(yaml.safe_dump(data, sort_keys=False))
    tmp.replace(path)  # a reader never sees half a file


def load(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ResultFileError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ResultFileError(f"{path} is not a relay identification result ({FORMAT!r})")
    if not isinstance(data.get("positions"), list) or not data["positions"]:
        raise ResultFileError(f"{path} holds no identified positions")
    return data


def gains_at(data: dict, kind: str, position: float) -> tuple[PidGains, float]:
    """The Ziegler-Nichols gains of `kind` identified nearest to `position` [m], and that position."""
    if kind not in ZIEGLER_NICHOLS:
        raise ResultFileError(f"unknown controller kind {kind!r} (one of {', '.join(ZIEGLER_NICHOLS)})")
    try:
        best = min(data["positions"], key=lambda p: abs(float(p["position_m"]) - position))
        g = best["ziegler_nichols"][kind]
        gains = PidGains(kind, float(g["kp_v_per_m"]), float(g["ti_s"]), float(g["td_s"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ResultFileError(f"malformed position entry: {exc!r}") from exc
    if not (math.isfinite(gains.kp) and gains.kp > 0 and gains.ti > 0 and gains.td >= 0):
        raise ResultFileError(f"implausible gains in the file: {gains}")
    return gains, float(best["position_m"])


def plot(data: dict, path: Path) -> None:
    """omega_crit, 2 pi / T_crit and xi over position with their polynomial fits, A_osc, as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pos = data["positions"]
    x = np.array([p["position_m"] for p in pos])
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    xx = np.linspace(x.min(), x.max(), 200)
    ax[0].plot(x * 1e3, [p["omega_crit_rad_s"] for p in pos], "o", label="omega_crit (eq. 7.2)")
    ax[0].plot(x * 1e3, [p["omega_osc_rad_s"] for p in pos], "s", label="2 pi / T_crit")
    fits = data.get("fits")
    if fits:
        ax[0].plot(xx * 1e3, np.polyval(fits["omega_crit_vs_x"], xx), "-",
                   label=f"order-2 fit (RMS {fits['omega_crit_rms_rad_s']:.2f} rad/s)")
    ax[0].set_ylabel("rad/s")
    ax[0].legend(loc="best")
    s = data["settings"]
    ax[0].set_title(f"relay identification, M = {s['relay_amplitude_v']:g} V, "
                    f"eps = {s['relay_hysteresis_m'] * 1e6:g} um, {data['rig_time_s']:.1f} s rig time")
    ax[1].plot(x * 1e3, [p["xi"] for p in pos], "o", label="xi (eq. 7.3)")
    if fits:
        ax[1].plot(xx * 1e3, np.polyval(fits["xi_vs_x"], xx), "-",
                   label=f"order-3 fit (RMS {fits['xi_rms']:.4f})")
    ax[1].set_ylabel("damping ratio")
    ax[1].legend(loc="best")
    ax[2].plot(x * 1e3, [p["a_osc_m"] * 1e6 for p in pos], "o-", label="A_osc")
    ax[2].set_ylabel("um")
    ax2 = ax[2].twinx()
    ax2.plot(x * 1e3, [p["t_crit_s"] * 1e3 for p in pos], "s--", color="C1", label="T_crit")
    ax2.set_ylabel("T_crit [ms]")
    ax[2].set_xlabel("piston position x [mm]")
    ax[2].legend(loc="upper left")
    ax2.legend(loc="upper right")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def as_ros_gains(g: PidGains) -> dict[str, Any]:
    """The PID node's parameters for these gains (gains.ti = 0 means no integral action)."""
    return {"gains.kp": g.kp, "gains.ti": 0.0 if math.isinf(g.ti) else g.ti, "gains.td": g.td}
