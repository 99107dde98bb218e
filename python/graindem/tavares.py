"""The Tavares breakage model's equations (numbers refer to the zhoumai22 paper).

One source of truth for the analysis side: the calibration fits and the synthetic
data generator call these functions, and the engine's Rust implementation is
tested against them. SI units throughout (specific energies in J/kg, sizes in m).
"""
from __future__ import annotations

import numpy as np
from scipy.special import erf, ndtri

__all__ = [
    "breakage_probability",
    "relative_energy",
    "e50",
    "damage",
    "fracture_energy_after_impact",
    "t10",
    "sample_fracture_energy",
]

_MAX_BRACKET_STEPS = 200  # safeguard; the bracket usually closes in under 10 steps


def _positive(name: str, value, allow_inf: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all((np.isfinite(arr) | (allow_inf & (arr == np.inf))) & (arr > 0)):
        raise ValueError(f"{name} must be {'' if allow_inf else 'finite and '}> 0, got {value!r}")
    return arr


def relative_energy(E, e_max=float("inf")):
    """Eq 2: E* = E_max E / (E_max - E); E* = E when E_max is infinite."""
    E = np.asarray(E, dtype=float)
    e_max = _positive("e_max", e_max, allow_inf=True)
    if np.all(np.isinf(e_max)):
        return E
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(E < e_max, e_max * E / (e_max - E), np.inf)


def breakage_probability(E, e50, sigma, e_max=float("inf")):
    """Eq 1-2: cumulative probability that a particle breaks at specific energy E (J/kg).

    P = 0 for E <= 0 and P = 1 for E >= e_max (the truncation).
    """
    E = np.asarray(E, dtype=float)
    e50 = _positive("e50", e50)
    sigma = _positive("sigma", sigma)
    e_star = relative_energy(np.maximum(E, 0.0), e_max)
    with np.errstate(divide="ignore"):
        z = (np.log(e_star) - np.log(e50)) / (np.sqrt(2.0) * sigma)
    p = 0.5 * (1.0 + erf(z))
    return p if p.ndim else float(p)


def e50(d, e_inf, d0, phi, kp_over_ks=0.0):
    """Eq 3: median specific fracture energy (J/kg) of particles of size d (m).

    E50 = E_inf / (1 + Kp/Ks) * [1 + (d0/d)^phi], d0 in m.
    """
    d = _positive("d", d)
    _positive("e_inf", e_inf)
    _positive("d0", d0)
    _positive("phi", phi)
    if not np.isfinite(kp_over_ks) or kp_over_ks < 0:
        raise ValueError(f"kp_over_ks must be finite and >= 0, got {kp_over_ks!r}")
    out = e_inf / (1.0 + kp_over_ks) * (1.0 + (d0 / d) ** phi)
    return out if np.ndim(out) else float(out)


def _damage_residual(D, x, gamma):
    """g(D) = D - [2γ x / (2γ - 5D + 5)]^(2γ/5) and its derivative g'(D).

    g(0) < 0 < g(1) for 0 < x < 1 and g is concave on [0, 1], so [0, 1] brackets exactly one root.
    """
    rest = 2.0 * gamma - 5.0 * D + 5.0
    p = 2.0 * gamma / 5.0
    h = (2.0 * gamma * x / rest) ** p
    return D - h, 1.0 - 5.0 * p * h / rest


def damage(x, gamma):
    """Eq 6: damage D in [0, 1) caused by an impact of relative energy x = e*Ek/E_f in [0, 1).

    Solved on the bracket [0, 1] (vectorised): a Newton step where it stays inside the
    current bracket, bisection otherwise, so it always converges to the bracketed root.
    x >= 1 means the particle breaks, which is not a damage state, so it is refused.
    """
    x = np.asarray(x, dtype=float)
    gamma = float(_positive("gamma", gamma))
    if not np.all(np.isfinite(x) & (x >= 0) & (x < 1)):
        raise ValueError(f"x = e*Ek/E_f must lie in [0, 1); got {x!r} (x >= 1 breaks the particle)")
    lo = np.zeros_like(x)
    hi = np.ones_like(x)
    D = np.full_like(x, 0.5)
    for _ in range(_MAX_BRACKET_STEPS):
        g, dg = _damage_residual(D, x, gamma)
        lo = np.where(g < 0, D, lo)
        hi = np.where(g < 0, hi, D)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = D - g / dg
        inside = np.isfinite(newton) & (newton > lo) & (newton < hi)
        D_next = np.where(inside, newton, 0.5 * (lo + hi))
        converged = np.all(np.abs(D_next - D) <= 1e-15) or np.all(hi - lo <= 1e-15)
        D = D_next
        if converged:
            break
    D = np.where(x == 0, 0.0, D)
    return D if D.ndim else float(D)


def fracture_energy_after_impact(e_f, energy, gamma):
    """Eq 5-6: fracture energy left after a sub-critical impact, E_f' = E_f (1 - D).

    energy is the specific energy the particle absorbs (e*Ek, J/kg). Particles with
    energy >= e_f break and get 0 (no strength left).
    """
    e_f = np.asarray(e_f, dtype=float)
    x = np.divide(energy, e_f, out=np.full_like(e_f, np.inf), where=e_f > 0)
    survives = x < 1
    D = damage(np.where(survives, x, 0.0), gamma)
    out = np.where(survives, e_f * (1.0 - D), 0.0)
    return out if out.ndim else float(out)


def t10(energy, e50, a, b, t10_max=float("inf")):
    """Eq 9: t10 = A [1 - exp(-b e*Ek / E50)], in the unit of A (fraction or percent),
    capped at t10_max (the paper's "Max t10"; same unit as A).

    energy is e*Ek in J/kg.
    """
    energy = np.asarray(energy, dtype=float)
    e50 = _positive("e50", e50)
    out = np.minimum(a * (1.0 - np.exp(-b * energy / e50)), t10_max)
    return out if np.ndim(out) else float(out)


def sample_fracture_energy(n, e50, sigma, e_max=float("inf"), rng=None):
    """Draw n specific fracture energies (J/kg) from the truncated log-normal of Eq 1-2.

    Inverse transform: E* = e50 exp(sigma z), then E = E_max E* / (E_max + E*).
    """
    e50 = float(_positive("e50", e50))
    sigma = float(_positive("sigma", sigma))
    e_max = float(_positive("e_max", e_max, allow_inf=True))
    rng = np.random.default_rng(rng)
    e_star = e50 * np.exp(sigma * ndtri(rng.uniform(size=n)))
    if np.isinf(e_max):
        return e_star
    return e_max * e_star / (e_max + e_star)
