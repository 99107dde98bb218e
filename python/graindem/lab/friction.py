"""Static friction from an inclined-plane device log: mu = tan(theta)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from graindem.lab.readers import Column, read_table
from graindem.lab.stats import group_summary

__all__ = ["COLUMNS", "static_friction", "read_friction_log"]

# one row per event: the plate angle at which `count` grains of `group` slid off
COLUMNS = [
    Column("group", kind="text"),
    Column("angle", dimension="angle", default_unit="deg", min=0.0, max=90.0, min_exclusive=True),
    Column("count", kind="integer", min=1),
]


def static_friction(angle, count, group) -> pd.DataFrame:
    """mu = tan(theta) per event, weighted by the grains counted at that angle (angle in rad)."""
    angle = np.asarray(angle, dtype=float)
    if np.any((angle <= 0) | (angle >= np.pi / 2)):
        raise ValueError("inclination angles must lie in (0, 90) degrees")
    return group_summary(np.tan(angle), group, weights=count)


def read_friction_log(path) -> pd.DataFrame:
    table = read_table(path, COLUMNS)
    return static_friction(table["angle"], table["count"], table["group"])
