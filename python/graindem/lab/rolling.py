"""Rolling friction from rolling distances on a slope, Eq 10."""
from __future__ import annotations

import numpy as np
import pandas as pd

from graindem.lab.readers import Column, read_table
from graindem.lab.stats import group_summary

__all__ = ["COLUMNS", "rolling_friction", "read_rolling_log"]

COLUMNS = [
    Column("group", kind="text"),
    Column("slope_angle", dimension="angle", default_unit="deg", min=0.0, max=90.0, min_exclusive=True),
    Column("slope_length", dimension="length", default_unit="mm", min=0.0, min_exclusive=True),
    Column("distance", dimension="length", default_unit="mm", min=0.0),
]


def rolling_friction(theta, l, s):
    """Eq 10: mu_r = l sin(theta) / (l cos(theta) + s); theta in rad, l and s in the same unit.

    The potential energy released down the slope equals the rolling resistance work along
    the slope's horizontal run (l cos theta) and the distance rolled on the flat (s).
    """
    theta, l, s = (np.asarray(v, dtype=float) for v in (theta, l, s))
    if np.any(l <= 0) or np.any(s < 0):
        raise ValueError("slope length must be > 0 and rolling distance >= 0")
    return l * np.sin(theta) / (l * np.cos(theta) + s)


def read_rolling_log(path) -> pd.DataFrame:
    t = read_table(path, COLUMNS)
    return group_summary(rolling_friction(t["slope_angle"], t["slope_length"], t["distance"]), t["group"])
