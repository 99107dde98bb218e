"""Figures of a study report that the calibration figures do not already draw."""
from __future__ import annotations

import numpy as np

from graindem.calibrate.figures import parity_axes
from graindem.experiments.roller_mill import draw_passing
from graindem.plotting import new_figure

__all__ = ["design_fit", "verification", "compression_vs_experiment", "milling_sizes"]


def design_fit(observed, predicted, uncertainty):
    """Simulated angle of each design run against the response surface's prediction."""
    fig, (ax,) = new_figure()
    ax.errorbar(observed, predicted, xerr=uncertainty, fmt="o", ms=4, label="design runs")
    parity_axes(ax, "simulated angle of repose (deg)", "response surface (deg)", observed, predicted)
    return fig


def verification(angles, measured_mean, measured_sd, predicted, interval):
    fig, (ax,) = new_figure()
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
    fig, (ax,) = new_figure()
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
    fig, (ax,) = new_figure()
    draw_passing(ax, sieves_mm, feed_passing, {f"product, seed {run['seed']}": run.get("product_passing") for run in runs})
    return fig
