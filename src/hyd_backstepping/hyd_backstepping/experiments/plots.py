"""Plots of runs on the rig (PNG), for people who would rather look than read."""
from __future__ import annotations

from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.experiments.tracking_run import TrackingRun


def plot_result(run: TrackingRun, path) -> None:
    """Reference and position, error, and the pump command (or the travel) of one run as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(run.t, run.x_ref * 1e3, label="reference x_d")
    if run.x_meas is not None:
        ax[0].plot(run.t, run.x_meas * 1e3, ".", ms=1, label="measured x")
    ax[0].plot(run.t, run.x_true * 1e3, "--", label="position x (true)")
    ax[0].set_ylabel("mm")
    ax[0].legend(loc="best")
    ax[0].set_title(f"{run.name}: max |e| {run.max_error * 1e6:.1f} um, RMS "
                    f"{run.rms_error * 1e6:.1f} um, max |u| {run.max_u:.2f} V")
    if run.x_meas is not None:
        ax[1].plot(run.t, (run.x_meas - run.x_ref) * 1e6, lw=0.6, label="measured - x_d")
    ax[1].plot(run.t, run.error * 1e6, label="true - x_d")
    ax[1].axhline(REQUIREMENT * 1e6, color="r", lw=0.8, ls=":")
    ax[1].axhline(-REQUIREMENT * 1e6, color="r", lw=0.8, ls=":",
                  label=f"{REQUIREMENT * 1e3:g} mm requirement")
    ax[1].set_ylabel("x - x_d [um]")
    ax[1].legend(loc="best")
    if run.u is not None:
        ax[2].plot(run.t, run.u, lw=0.6)
        ax[2].set_ylabel("u [V]")
    else:
        ax[2].plot(run.t, (run.x_true - run.x_true[0]) * 1e3, lw=0.8)
        ax[2].set_ylabel("x - x(0) [mm]")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
