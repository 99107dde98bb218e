"""Figures of the calibration study: fits drawn with their data."""
from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd

from graindem.plotting import new_figure

__all__ = ["rsm_contours", "observed_vs_predicted", "size_effect", "probability_plots", "drop_weight_fit",
           "repose_fit", "compression_curves"]


def rsm_contours(surface, labels, marks: dict[str, dict]):
    """Contours of the fitted surface for each pair of factors, the others at the design centre.

    marks: legend label -> point (actual units) drawn on every panel.
    """
    pairs = list(combinations(range(len(surface.factors)), 2))
    fig, axes = new_figure(len(pairs), 1, (4.6, 4.0))
    centre = {f: 0.5 * sum(surface.ranges[f]) for f in surface.factors}
    for ax, (i, j) in zip(axes, pairs):
        fi, fj = surface.factors[i], surface.factors[j]
        gi = np.linspace(*surface.ranges[fi], 60)
        gj = np.linspace(*surface.ranges[fj], 60)
        A, B = np.meshgrid(gi, gj)
        grid = pd.DataFrame({f: np.full(A.size, centre[f]) for f in surface.factors})
        grid[fi], grid[fj] = A.ravel(), B.ravel()
        Z = surface.predict(grid).reshape(A.shape)
        cs = ax.contour(A, B, Z, levels=12, cmap="viridis")
        ax.clabel(cs, fontsize=7, fmt="%.1f")
        for (name, point), marker in zip(marks.items(), "o^sD"):
            ax.plot(point[fi], point[fj], marker, ms=8, label=name)
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
        others = [labels[k] for k in range(len(labels)) if k not in (i, j)]
        ax.set_title(f"{surface.response}; {', '.join(others)} at centre", fontsize=9)
    axes[0].legend(fontsize=7, loc="lower right")
    return fig


def parity_axes(ax, xlabel: str, ylabel: str, *values) -> None:
    """Identity line over the range of `values` (with half a unit of margin), labels, legend."""
    lim = [min(np.min(v) for v in values) - 0.5, max(np.max(v) for v in values) + 0.5]
    ax.plot(lim, lim, "k--", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)


def observed_vs_predicted(observed, fitted, printed):
    fig, (ax,) = new_figure()
    ax.plot(observed, fitted, "o", label="least squares fit to Table 4")
    ax.plot(observed, printed, "x", label="Eq 15 as printed")
    parity_axes(ax, "angle of repose, Table 4 (deg)", "model (deg)", observed, printed)
    return fig


def size_effect(d_mm, e50, curves: dict[str, tuple]):
    """E50 against size with Eq 3 curves: name -> (e_inf J/kg, d0 m, phi)."""
    from graindem import tavares

    fig, (ax,) = new_figure()
    ax.plot(d_mm, e50, "ko", label="Table 6")
    grid = np.linspace(min(d_mm) * 0.95, max(d_mm) * 1.05, 200)
    for name, (e_inf, d0, phi) in curves.items():
        ax.plot(grid, tavares.e50(grid * 1e-3, e_inf, d0, phi), label=name)
    ax.set_yscale("log")
    ax.set_xlabel("equivalent diameter (mm)")
    ax.set_ylabel("E50 (J/kg)")
    ax.legend(fontsize=8)
    return fig


def probability_plots(classes: list[tuple[str, np.ndarray, object]]):
    """Per class: rank probabilities (Eq 17) of the energies and the fitted Eq 1 curve."""
    from graindem import tavares
    from graindem.lab.compression import rank_probability

    fig, axes = new_figure(len(classes), 1, (3.6, 3.4))
    for ax, (name, energies, fit) in zip(axes, classes):
        E = np.sort(energies)
        ax.plot(E, rank_probability(E), "o", ms=4, label="Eq 17")
        grid = np.geomspace(E.min() * 0.7, E.max() * 1.3, 200)
        ax.plot(grid, tavares.breakage_probability(grid, fit.e50, fit.sigma, fit.e_max),
                label=f"E50={fit.e50:.0f}, σ={fit.sigma:.2f}")
        ax.set_xscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("E (J/kg)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("P(E)")
    return fig


def drop_weight_fit(table, fit):
    fig, (ax,) = new_figure()
    ax.step(table["impact"], table["probability"], where="post", label="synthetic drop-weight counts")
    ax.plot(fit.impacts, fit.predicted, "-", label=f"Eq 1-2, 5-6 with γ = {fit.gamma:.2f}")
    ax.set_xlabel("impact number")
    ax.set_ylabel("fraction broken")
    ax.legend(fontsize=8)
    return fig


def repose_fit(image, result):
    fig, (ax,) = new_figure(size=(6.0, 4.0))
    ax.imshow(image, cmap="gray")
    h = image.shape[0]
    for flank in result.flanks:
        x = flank.columns
        ax.plot(x, h - (flank.intercept + flank.slope * x), "r-", lw=1.5)
    ax.set_title(f"angle of repose {result.angle_deg:.2f} ± {result.stderr_deg:.2f} deg", fontsize=9)
    ax.axis("off")
    return fig


def compression_curves(curves: list[tuple[str, np.ndarray, np.ndarray, float, float]]):
    """A few force-displacement curves with their detected fracture points (mm, N)."""
    fig, (ax,) = new_figure()
    for name, x, f, xc, fc in curves:
        line, = ax.plot(x, f, lw=0.8, label=name)
        ax.plot(xc, fc, "o", color=line.get_color())
    ax.set_xlabel("displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.legend(fontsize=7)
    return fig
