"""Box-Behnken designs in actual and coded units."""
from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["box_behnken", "code", "decode"]


def _check_factors(factors: dict) -> None:
    if len(factors) < 3:
        raise ValueError(f"a Box-Behnken design needs at least 3 factors, got {list(factors)}")
    for name, bounds in factors.items():
        lo, hi = bounds
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"factor {name!r}: need low < high, got ({lo!r}, {hi!r})")


def code(values, lo: float, hi: float):
    """Actual -> coded units: lo -> -1, hi -> +1."""
    return (np.asarray(values, dtype=float) - 0.5 * (lo + hi)) / (0.5 * (hi - lo))


def decode(coded, lo: float, hi: float):
    """Coded -> actual units."""
    return 0.5 * (lo + hi) + np.asarray(coded, dtype=float) * 0.5 * (hi - lo)


def box_behnken(factors: dict[str, tuple[float, float]], center: int = 5) -> pd.DataFrame:
    """Box-Behnken design: columns run, each factor in actual units and '<name>_coded'.

    Runs are in the standard order of pydoe.bbdesign (edge midpoints, then the centre
    replicates); randomise the run order before running real experiments.
    """
    from pydoe import bbdesign

    _check_factors(factors)
    if int(center) != center or center < 1:
        raise ValueError(f"center must be a positive integer number of centre runs, got {center!r}")
    coded = bbdesign(len(factors), center=int(center))
    frame = {"run": np.arange(1, len(coded) + 1)}
    for j, (name, (lo, hi)) in enumerate(factors.items()):
        frame[name] = decode(coded[:, j], lo, hi)
    for j, name in enumerate(factors):
        frame[f"{name}_coded"] = coded[:, j]
    return pd.DataFrame(frame)
