"""Damage coefficient gamma from repeated drop-weight impacts (Eq 5-6), and t10 parameters (Eq 9)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from graindem import tavares

__all__ = ["impacts_to_fracture", "breakage_thresholds", "breakage_by_impact", "GammaFit", "fit_damage_gamma", "T10Fit", "fit_t10"]

def impacts_to_fracture(e_f0, energy, gamma, n_max: int) -> np.ndarray:
    """Impact number at which each particle of initial fracture energy e_f0 breaks under
    repeated impacts of specific energy `energy` (e*Ek, J/kg); n_max + 1 if it survives n_max.

    Forward simulation with Eq 5-6, as the engine does it."""
    e_f = np.asarray(e_f0, dtype=float).copy()
    out = np.full(e_f.shape, n_max + 1)
    for n in range(1, n_max + 1):
        alive = out > n_max
        out[alive & (energy >= e_f)] = n
        alive = out > n_max
        e_f[alive] = tavares.fracture_energy_after_impact(e_f[alive], energy, gamma)
    return out


def _strength_before(e_after: float, energy: float, gamma: float) -> float:
    """The fracture energy a particle had before an impact that left it with e_after.

    Eq 6 is explicit in x when written for D: x(D) = D^(5/2γ) (2γ - 5D + 5) / (2γ), and
    e_after / energy = (1 - D) / x(D) falls monotonically from +inf to 0 on (0, 1).
    """
    q = 5.0 / (2.0 * gamma)
    log_x = lambda D: q * math.log(D) + math.log((2.0 * gamma - 5.0 * D + 5.0) / (2.0 * gamma))  # noqa: E731
    target = math.log(e_after / energy)
    D = optimize.brentq(lambda D: math.log1p(-D) - log_x(D) - target, 1e-300, 1.0 - 1e-16, xtol=1e-300,
                        rtol=1e-15, maxiter=500)
    return energy / math.exp(log_x(D))


def breakage_thresholds(n_max: int, energy, gamma) -> np.ndarray:
    """T_n, n = 1..n_max: a particle breaks by impact n exactly when its initial fracture
    energy is at most T_n (a stronger particle always outlasts a weaker one).

    T_1 = energy; T_(n+1) is the strength that one impact reduces to T_n."""
    if not energy > 0 or not gamma > 0:
        raise ValueError(f"impact energy and gamma must be > 0, got {energy!r}, {gamma!r}")
    out = np.empty(n_max)
    out[0] = energy
    for n in range(1, n_max):
        out[n] = _strength_before(out[n - 1], energy, gamma)
    return out


def breakage_by_impact(n_max: int, energy, e50, sigma, gamma, e_max=float("inf")) -> np.ndarray:
    """P(broken by impact n), n = 1..n_max, integrated over the fracture-energy distribution:
    P_n = P(T_n) of Eq 1-2 with the thresholds T_n of Eq 5-6."""
    return np.asarray(tavares.breakage_probability(breakage_thresholds(n_max, energy, gamma), e50, sigma, e_max),
                      dtype=float)


@dataclass(frozen=True)
class GammaFit:
    gamma: float
    sse: float
    rmse: float
    impacts: np.ndarray
    observed: np.ndarray
    predicted: np.ndarray
    profile: tuple          # (gammas, sse) scanned, to show how well the data pin gamma down


def fit_damage_gamma(impacts, probability, energy, e50, sigma, e_max=float("inf"),
                     bounds=(0.05, 100.0)) -> GammaFit:
    """gamma minimising sum (P_model(n) - P_observed(n))^2 over the impact numbers given.

    P_model is breakage_by_impact (Eq 1-2 and 5-6). A log-spaced scan of gamma brackets the
    minimum, then a bounded scalar search refines it.
    """
    n = np.asarray(impacts, dtype=int)
    p = np.asarray(probability, dtype=float)
    if n.shape != p.shape or n.size < 2 or np.any(n < 1):
        raise ValueError("need >= 2 impact numbers (>= 1) with one observed probability each")
    if np.any((p < 0) | (p > 1)):
        raise ValueError("observed probabilities must lie in [0, 1]")
    n_max = int(n.max())

    def sse(log_g):
        model = breakage_by_impact(n_max, energy, e50, sigma, np.exp(log_g), e_max)[n - 1]
        return float(np.sum((model - p) ** 2))

    scan = np.linspace(np.log(bounds[0]), np.log(bounds[1]), 41)
    values = np.array([sse(g) for g in scan])
    i = int(values.argmin())
    lo, hi = scan[max(i - 1, 0)], scan[min(i + 1, scan.size - 1)]
    res = optimize.minimize_scalar(sse, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    gamma = float(np.exp(res.x))
    model = breakage_by_impact(n_max, energy, e50, sigma, gamma, e_max)[n - 1]
    return GammaFit(gamma, float(res.fun), float(np.sqrt(res.fun / n.size)), n, p, model,
                    (np.exp(scan), values))


@dataclass(frozen=True)
class T10Fit:
    a: float
    b: float
    stderr: tuple
    r2: float


def fit_t10(energy_ratio, t10_values) -> T10Fit:
    """A and b of Eq 9, t10 = A [1 - exp(-b x)] with x = e*Ek/E50, by least squares.

    Needs (x, t10) pairs at several energies; A is in the unit of t10 (fraction or percent).
    """
    x = np.asarray(energy_ratio, dtype=float)
    y = np.asarray(t10_values, dtype=float)
    if x.shape != y.shape or x.size < 3 or np.any(x <= 0):
        raise ValueError("need >= 3 pairs of positive energy ratios and t10 values")
    f = lambda xx, a, b: tavares.t10(xx, 1.0, a, b)  # noqa: E731  (x is already e*Ek/E50)
    popt, pcov = optimize.curve_fit(f, x, y, p0=[max(y.max() * 1.5, 1e-6), 1.0 / x.mean()],
                                    bounds=([0, 0], [np.inf, np.inf]), maxfev=20000)
    r2 = 1.0 - np.sum((y - f(x, *popt)) ** 2) / np.sum((y - y.mean()) ** 2)
    return T10Fit(float(popt[0]), float(popt[1]), tuple(np.sqrt(np.diag(pcov)).tolist()), float(r2))
