"""Grouped summaries shared by the lab reductions (friction, rolling, restitution)."""
from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["group_summary"]


def _weighted(values: np.ndarray, weights: np.ndarray) -> tuple[float, float, float]:
    n = weights.sum()
    mean = float(np.sum(weights * values) / n)
    # frequency weights: each weight counts grains, so the sample SD uses n - 1
    sd = float(np.sqrt(np.sum(weights * (values - mean) ** 2) / (n - 1))) if n > 1 else float("nan")
    return float(n), mean, sd


def group_summary(values, groups, weights=None) -> pd.DataFrame:
    """Mean and sample SD per group, then two overall rows.

    weights are grain counts (frequency weights). "overall" pools every grain;
    "mean of groups" is the plain mean of the group means, the figure papers often print.
    """
    values = np.asarray(values, dtype=float)
    weights = np.ones_like(values) if weights is None else np.asarray(weights, dtype=float)
    groups = pd.Series(np.asarray(groups)).astype(str)
    rows = []
    for name in pd.unique(groups):
        sel = (groups == name).to_numpy()
        n, mean, sd = _weighted(values[sel], weights[sel])
        rows.append({"group": name, "n": n, "mean": mean, "sd": sd})
    n, mean, sd = _weighted(values, weights)
    rows.append({"group": "overall", "n": n, "mean": mean, "sd": sd})
    means = np.array([r["mean"] for r in rows[:-1]])
    rows.append({"group": "mean of groups", "n": float(len(means)), "mean": float(means.mean()),
                 "sd": float(means.std(ddof=1)) if len(means) > 1 else float("nan")})
    return pd.DataFrame(rows)
