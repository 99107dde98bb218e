"""Drop-weight impacts: impact energy (Eq 13-14), collision energy ratio (Eq 4, 7),
breakage probability against impact number."""
from __future__ import annotations

import numpy as np
import pandas as pd

from graindem.lab.readers import Column, read_table

__all__ = ["COLUMNS", "impact_energy", "plane_strain_modulus", "collision_energy_ratio",
           "breakage_vs_impacts", "read_drop_weight_log"]

# one row per grain: impacts survived or needed, and whether it broke (False: test stopped)
COLUMNS = [
    Column("grain", kind="text"),
    Column("impacts", kind="integer", min=1),
    Column("broke", kind="boolean"),
]


def impact_energy(ball_mass, drop_height, grain_mass, g=9.81, e=1.0) -> float:
    """Eq 13-14: Ek = m_b v0^2 e / (2 m0) with v0 = sqrt(2 g H1), J/kg (SI inputs)."""
    for name, v in (("ball_mass", ball_mass), ("drop_height", drop_height), ("grain_mass", grain_mass), ("g", g)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    if not 0 < e <= 1:
        raise ValueError(f"collision energy ratio e must lie in (0, 1], got {e!r}")
    v0_squared = 2.0 * g * drop_height
    return ball_mass * v0_squared * e / (2.0 * grain_mass)


def plane_strain_modulus(young, poisson) -> float:
    """Eq 4: K = Y / (1 - nu^2)."""
    if not (young > 0 and -1 < poisson < 0.5):
        raise ValueError(f"need Young's modulus > 0 and Poisson ratio in (-1, 0.5), got {young!r}, {poisson!r}")
    return young / (1.0 - poisson**2)


def collision_energy_ratio(k_particle, k_other) -> float:
    """Eq 7: e = 1 / (1 + Kp/Ks), the share of the impact energy the particle absorbs."""
    if not (k_particle > 0 and k_other > 0):
        raise ValueError("stiffnesses must be > 0")
    return 1.0 / (1.0 + k_particle / k_other)


def breakage_vs_impacts(impacts, broke) -> pd.DataFrame:
    """Cumulative fraction of all grains broken by impact n, for n = 1 .. max(impacts).

    Grains that never broke stay in the denominator (right-censored at their last impact),
    so the curve is not biased upward by dropping them.
    """
    impacts = np.asarray(impacts, dtype=int)
    broke = np.asarray(broke, dtype=bool)
    if impacts.size == 0 or np.any(impacts < 1):
        raise ValueError("need at least one grain and impact counts >= 1")
    n = np.arange(1, impacts.max() + 1)
    broken = np.array([np.sum(broke & (impacts <= k)) for k in n])
    return pd.DataFrame({"impact": n, "broken": broken, "probability": broken / impacts.size})


def read_drop_weight_log(path) -> pd.DataFrame:
    t = read_table(path, COLUMNS)
    return breakage_vs_impacts(t["impacts"], t["broke"])
