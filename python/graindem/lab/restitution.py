"""Coefficient of restitution from the 45-degree rebound device, Eq 11."""
from __future__ import annotations

import numpy as np
import pandas as pd

from graindem.lab.readers import Column, read_table
from graindem.lab.stats import group_summary

__all__ = ["COLUMNS", "restitution", "read_restitution_log"]

COLUMNS = [
    Column("drop", kind="text"),
    Column("drop_height", dimension="length", default_unit="mm", min=0.0, min_exclusive=True),
    Column("fall_height", dimension="length", default_unit="mm", min=0.0, min_exclusive=True),
    Column("rebound_distance", dimension="length", default_unit="mm", min=0.0),
    Column("valid", kind="boolean"),
]


def restitution(L1, H, h):
    """Eq 11: e = L1 / (2 sqrt(H h)).

    H: drop height onto the 45-degree plate (impact speed sqrt(2gH)); h: fall height from the
    impact point to the landing plane after the horizontal rebound; L1: horizontal distance.
    """
    L1, H, h = (np.asarray(v, dtype=float) for v in (L1, H, h))
    if np.any(H <= 0) or np.any(h <= 0) or np.any(L1 < 0):
        raise ValueError("heights must be > 0 and the rebound distance >= 0")
    return L1 / (2.0 * np.sqrt(H * h))


def read_restitution_log(path) -> pd.DataFrame:
    """Per drop height and overall, from the valid rebounds only (those that landed on the tape)."""
    t = read_table(path, COLUMNS)
    t = t[t["valid"]]
    if t.empty:
        raise ValueError(f"{path}: no valid rebounds")
    return group_summary(restitution(t["rebound_distance"], t["drop_height"], t["fall_height"]), t["drop"])
