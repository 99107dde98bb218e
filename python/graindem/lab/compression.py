"""Uniaxial compression: fracture point, specific fracture energy (Eq 16), rank probability (Eq 17)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from graindem.lab.readers import Column, LabDataError, read_table
from graindem.lab.size import equivalent_diameter

__all__ = [
    "GRAIN_COLUMNS", "CURVE_COLUMNS", "FracturePoint", "fracture_point", "fracture_energy",
    "rank_probability", "reduce_compression", "reduce_curves",
]

GRAIN_COLUMNS = [
    Column("grain", kind="text"),
    Column("length", dimension="length", default_unit="mm", min=0.0, max=50.0, min_exclusive=True),
    Column("width", dimension="length", default_unit="mm", min=0.0, max=50.0, min_exclusive=True),
    Column("thickness", dimension="length", default_unit="mm", min=0.0, max=50.0, min_exclusive=True),
    Column("mass", dimension="mass", default_unit="g", min=0.0, max=10.0, min_exclusive=True),
]
CURVE_COLUMNS = [
    Column("grain", kind="text"),
    Column("displacement", dimension="length", default_unit="mm", min=-1.0, max=50.0),
    Column("force", dimension="force", default_unit="N", min=-1e3, max=1e5),
]


@dataclass(frozen=True)
class FracturePoint:
    index: int            # sample index of the peak before the drop
    displacement: float   # m
    force: float          # N


def fracture_point(displacement, force, drop_fraction: float = 0.3, min_peak_fraction: float = 0.2) -> FracturePoint:
    """The first major force drop: the running peak before the force falls below
    (1 - drop_fraction) of it.

    Peaks lower than min_peak_fraction of the curve's maximum are ignored, so seating noise
    at first contact does not count as fracture. Raises ValueError if the curve never drops.
    """
    x = np.asarray(displacement, dtype=float)
    f = np.asarray(force, dtype=float)
    if x.shape != f.shape or x.size < 3:
        raise ValueError("displacement and force must be arrays of equal length >= 3")
    if np.any(np.diff(x) < 0):
        raise ValueError("displacement must be non-decreasing (sort the curve by displacement)")
    if not (0 < drop_fraction < 1 and 0 <= min_peak_fraction < 1):
        raise ValueError("drop_fraction must lie in (0, 1) and min_peak_fraction in [0, 1)")
    floor = min_peak_fraction * f.max()
    peak = 0
    for i in range(1, f.size):
        if f[i] > f[peak]:
            peak = i
        elif f[peak] >= floor and f[i] < (1.0 - drop_fraction) * f[peak]:
            return FracturePoint(peak, float(x[peak]), float(f[peak]))
    raise ValueError(f"no force drop of {drop_fraction:.0%} found: the curve never fractures")


def fracture_energy(displacement, force, point: FracturePoint) -> float:
    """Eq 16 numerator: work (J) from first contact to the fracture point, trapezoid rule.

    Force before contact is ~0, so integrating from the first sample is integrating from contact.
    """
    x = np.asarray(displacement, dtype=float)[: point.index + 1]
    f = np.clip(np.asarray(force, dtype=float)[: point.index + 1], 0.0, None)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


def rank_probability(values) -> np.ndarray:
    """Eq 17: P_i = (i - 0.5)/N for the i-th smallest value, returned in the input's order."""
    values = np.asarray(values, dtype=float)
    ranks = np.argsort(np.argsort(values, kind="stable"), kind="stable") + 1
    return (ranks - 0.5) / values.size


def reduce_compression(grains_path, curves_path, drop_fraction=0.3, min_peak_fraction=0.2,
                       curves_sheet: str | None = None) -> pd.DataFrame:
    """Per grain: equivalent diameter, mass, fracture force and displacement, W (J) and E = W/m (J/kg)."""
    grains = read_table(grains_path, GRAIN_COLUMNS)
    curves = read_table(curves_path, CURVE_COLUMNS, sheet=curves_sheet)
    return reduce_curves(grains, curves, drop_fraction, min_peak_fraction)


def reduce_curves(grains: pd.DataFrame, curves: pd.DataFrame, drop_fraction=0.3, min_peak_fraction=0.2) -> pd.DataFrame:
    """reduce_compression on tables already read (GRAIN_COLUMNS and CURVE_COLUMNS, SI)."""
    grains_path, curves_path = grains.attrs.get("source", "grains"), curves.attrs.get("source", "curves")
    rows = []
    for _, g in grains.iterrows():
        curve = curves[curves["grain"] == g["grain"]]
        if curve.empty:
            raise LabDataError(curves_path, f"no force-displacement curve for grain {g['grain']!r}",
                               column="grain", allowed=f"grains listed in {grains_path}")
        curve = curve.sort_values("displacement", kind="stable")
        try:
            point = fracture_point(curve["displacement"], curve["force"], drop_fraction, min_peak_fraction)
        except ValueError as exc:
            raise LabDataError(curves_path, f"grain {g['grain']!r}: {exc}", column="force") from None
        work = fracture_energy(curve["displacement"], curve["force"], point)
        rows.append({
            "grain": g["grain"], "length": g["length"], "width": g["width"], "thickness": g["thickness"],
            "mass": g["mass"],
            "equivalent_diameter": float(equivalent_diameter(g["length"], g["width"], g["thickness"])),
            "fracture_force": point.force, "fracture_displacement": point.displacement,
            "fracture_work": work, "specific_fracture_energy": work / g["mass"],
        })
    return pd.DataFrame(rows)
