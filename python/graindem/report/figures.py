"""Figures of a study report that the calibration figures do not already draw."""
from __future__ import annotations

import numpy as np

from graindem.calibrate.figures import _figure, parity_axes

__all__ = ["design_fit", "verification", "compression_vs_experiment", "milling_sizes"]


def design_fit(observed, predicted, uncertainty):
    """Simulated angle of each design run against the response surface's prediction."""
    fig, (ax,) = _figure()
    ax.errorbar(observed, predicted, xerr=uncertainty, fmt="o", ms=4, label="design runs")
    parity_axes(ax, "simulated angle of repose (deg)", "response surface (deg)", observed, predicted)
    return fig


def verification(angles, measured_mean, measured_sd, predicted, interval):
    fig, (ax,) = _figure()
    x = np.arange(1, len(angles) + 1)
    ax.plot(x, angles, "o", label="verification replicates")
    ax.axhspan(measured_mean - measured_sd, measured_mean + measured_sd, color="C1", alpha=0.2,
               label="measured ± SD")
    ax.axhline(measured_mean, color="C1")
    ax.errorbar([len(angles) + 1], [predicted], yerr=[[predicted - interval[0]], [interval[1] - predicted]],
                fmt="s", color="C2", label="response surface, prediction interval")
    ax.set_xlabel("replicate")
    ax.set_ylabel("angle of repose (deg)")
    ax.legend(fontsize=8)
    return fig


def compression_vs_experiment(runs, experimental):
    """Simulated force-displacement curves over the experimental one (mm, N)."""
    fig, (ax,) = _figure()
    ax.plot(experimental["displacement_mm"], experimental["force_N"], "k-", lw=1.5,
            label=f"experiment, grain {experimental['grain'][0]}")
    for run in runs:
        curve = np.asarray(run["curve"], dtype=float).reshape(-1, 2)
        ax.plot(curve[:, 0], curve[:, 1], lw=0.9, label=f"graindem, seed {run['seed']}")
    ax.set_xlabel("displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.legend(fontsize=7)
    return fig


def milling_sizes(sieves_mm, feed_passing, runs):
    """Cumulative passing of the feed and of each milling run's product at the sieves (mm)."""
    fig, (ax,) = _figure()
    ax.semilogx(sieves_mm, np.array(feed_passing, float), "k--o", ms=3, label="feed")
    for run in runs:
        if run.get("product_passing") is not None:   # None at a sieve finer than d_min: not drawn
            ax.semilogx(sieves_mm, np.array(run["product_passing"], float), "-o", ms=3, lw=0.9,
                        label=f"product, seed {run['seed']}")
    ax.minorticks_off()
    ax.set_xticks(sieves_mm, [f"{d:g}" for d in sieves_mm], rotation=45)
    ax.set_xlabel("sieve size (mm, volume-equivalent diameter)")
    ax.set_ylabel("cumulative mass fraction passing")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    return fig
