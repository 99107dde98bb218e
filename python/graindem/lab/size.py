"""Equivalent diameter (Eq 12) and size classes."""
from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["equivalent_diameter", "assign_size_classes", "class_weights"]


def equivalent_diameter(L, W, T):
    """Eq 12: De = [L (W + T)^2 / 4]^(1/3), the diameter of a sphere of the grain's ellipsoid volume."""
    L, W, T = (np.asarray(v, dtype=float) for v in (L, W, T))
    if np.any(L <= 0) or np.any(W <= 0) or np.any(T <= 0):
        raise ValueError("length, width and thickness must be > 0")
    return np.cbrt(L * (W + T) ** 2 / 4.0)


def assign_size_classes(de, centres) -> np.ndarray:
    """Index of the nearest class centre for each diameter (class boundaries at the midpoints)."""
    de = np.asarray(de, dtype=float)
    centres = np.asarray(centres, dtype=float)
    if np.any(np.diff(centres) <= 0):
        raise ValueError("size class centres must be strictly increasing")
    edges = 0.5 * (centres[1:] + centres[:-1])
    return np.searchsorted(edges, de)


def class_weights(labels, n_classes: int) -> pd.DataFrame:
    """Grain count and number fraction of each class."""
    counts = np.bincount(np.asarray(labels, dtype=int), minlength=n_classes)
    return pd.DataFrame({"class": np.arange(n_classes), "n": counts, "weight": counts / counts.sum()})
