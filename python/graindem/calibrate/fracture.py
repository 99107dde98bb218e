"""Fracture-energy distributions (Eq 1-2), their size effect (Eq 3) and weighted medians."""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from graindem import tavares
from graindem.lab.compression import rank_probability

__all__ = ["LognormalFit", "fit_lognormal", "weighted_e50", "SizeEffectFit", "fit_size_effect",
           "IllConditionedWarning"]


class IllConditionedWarning(UserWarning):
    """A fit whose parameters the data do not pin down."""


@dataclass(frozen=True)
class LognormalFit:
    e50: float            # J/kg
    sigma: float
    e_max: float          # truncation used (inf: none)
    method: str
    n: int
    r2: float             # of Eq 1 against the rank probabilities (Eq 17)
    ks_statistic: float
    ks_pvalue: float      # optimistic: the parameters were estimated from the same sample


def fit_lognormal(energies, e_max: float = float("inf"), method: str = "rank") -> LognormalFit:
    """Fit Eq 1-2 to specific fracture energies (J/kg) of one size class.

    method "rank": least squares of Eq 1 against P_i = (i - 0.5)/N (Eq 17), the paper's way;
    method "mle": maximum likelihood (closed form on ln E*).
    Goodness of fit: R^2 against the rank probabilities and a Kolmogorov-Smirnov test.
    """
    E = np.sort(np.asarray(energies, dtype=float))
    if E.size < 3 or not np.all(np.isfinite(E) & (E > 0)):
        raise ValueError("need at least 3 finite, positive fracture energies")
    if not e_max > E.max():
        raise ValueError(f"e_max = {e_max:g} J/kg must exceed the largest fracture energy {E.max():g} J/kg")
    ln_star = np.log(tavares.relative_energy(E, e_max))
    p = rank_probability(E)
    if method == "mle":
        # ln E* is normal and dE*/dE does not depend on (E50, sigma): closed form, truncated or not
        mu, sigma = ln_star.mean(), float(ln_star.std(ddof=0))
    elif method == "rank":
        z = stats.norm.ppf(p)
        slope, mu0 = np.polyfit(z, ln_star, 1)
        resid = lambda th: tavares.breakage_probability(E, np.exp(th[0]), np.exp(th[1]), e_max) - p  # noqa: E731
        res = optimize.least_squares(resid, [mu0, np.log(max(slope, 1e-6))])
        mu, sigma = res.x[0], float(np.exp(res.x[1]))
    else:
        raise ValueError(f"method must be 'rank' or 'mle', got {method!r}")
    e50 = float(np.exp(mu))
    model = tavares.breakage_probability(E, e50, sigma, e_max)
    r2 = 1.0 - np.sum((p - model) ** 2) / np.sum((p - p.mean()) ** 2)
    ks = stats.kstest(E, lambda x: tavares.breakage_probability(x, e50, sigma, e_max))
    return LognormalFit(e50, sigma, float(e_max), method, int(E.size), float(r2), float(ks.statistic), float(ks.pvalue))


def weighted_e50(e50s, weights, mean: str = "arithmetic", sigmas=None) -> float:
    """E50 of the population from the classes' E50 and number fractions.

    mean: "arithmetic" sum(w E50) (the paper's wording, "weighted average"); "geometric"
    exp(sum(w ln E50)); "mixture" the median of the weighted mixture of the classes'
    log-normals (needs sigmas): the energy at which half of the population breaks.
    """
    e = np.asarray(e50s, dtype=float)
    w = np.asarray(weights, dtype=float)
    if e.shape != w.shape or np.any(w < 0) or not np.isclose(w.sum(), 1.0, atol=1e-6):
        raise ValueError(f"weights must be >= 0, one per class and sum to 1; got {w.tolist()} (sum {w.sum():g})")
    if mean == "arithmetic":
        return float(np.sum(w * e))
    if mean == "geometric":
        return float(np.exp(np.sum(w * np.log(e))))
    if mean == "mixture":
        if sigmas is None:
            raise ValueError("mean='mixture' needs the classes' sigmas")
        s = np.asarray(sigmas, dtype=float)
        cdf = lambda x: float(np.sum(w * stats.norm.cdf((np.log(x) - np.log(e)) / s))) - 0.5  # noqa: E731
        return float(optimize.brentq(cdf, e.min() * 1e-3, e.max() * 1e3))
    raise ValueError(f"mean must be 'arithmetic', 'geometric' or 'mixture', got {mean!r}")


@dataclass(frozen=True)
class SizeEffectFit:
    e_inf: float          # J/kg
    d0: float             # m
    phi: float
    kp_over_ks: float
    r2: float
    stderr: dict          # asymptotic standard errors (same units as the parameters)
    correlation: np.ndarray   # parameter correlation matrix, order e_inf, d0, phi
    condition_number: float   # of J^T J in relative (log) parameters
    dof: int                  # residual degrees of freedom
    local_minima: list = field(default_factory=list)   # distinct (sse, e_inf, d0, phi) found
    warnings: list = field(default_factory=list)

    def predict(self, d):
        return tavares.e50(d, self.e_inf, self.d0, self.phi, self.kp_over_ks)


def fit_size_effect(d, e50, kp_over_ks: float = 0.0, n_starts: int = 60, seed: int = 0) -> SizeEffectFit:
    """Fit Eq 3 (E_inf, d0, phi) to class E50 values (J/kg) at sizes d (m).

    Nonlinear least squares in log-parameters (all three stay positive) from many starting
    points; standard errors and correlations from the Jacobian at the best minimum. Warns
    (IllConditionedWarning) when the data cannot pin the parameters down: residual degrees
    of freedom < 3, parameter correlations above 0.99 or a condition number above 1e8.
    """
    d = np.asarray(d, dtype=float)
    y = np.asarray(e50, dtype=float)
    if d.shape != y.shape or d.size < 3:
        raise ValueError("need at least 3 (d, E50) pairs of equal length")
    if np.any(d <= 0) or np.any(y <= 0):
        raise ValueError("sizes and E50 values must be > 0")
    k = 1.0 + kp_over_ks

    def model(th, dd):
        e_inf, d0, phi = np.exp(th)
        return e_inf / k * (1.0 + (d0 / dd) ** phi)

    rng = np.random.default_rng(seed)
    starts = np.column_stack([
        np.log(y.min() * k * rng.uniform(0.01, 1.0, n_starts)),
        np.log(d.mean() * rng.uniform(0.5, 2.0, n_starts)),
        np.log(rng.uniform(0.5, 30.0, n_starts)),
    ])
    fits = []
    for s in starts:
        with np.errstate(over="ignore", invalid="ignore"):
            r = optimize.least_squares(lambda th: model(th, d) - y, s, method="lm", max_nfev=5000)
        if r.success and np.all(np.isfinite(r.fun)):
            fits.append(r)
    if not fits:
        raise RuntimeError("Eq 3 fit did not converge from any starting point")
    best = min(fits, key=lambda r: r.cost)
    minima = []
    for r in sorted(fits, key=lambda r: r.cost):
        p = np.exp(np.clip(r.x, -700, 700))
        # phi -> 0 or d0 -> infinity collapse Eq 3 to a constant: not a distinct solution
        if 1e-3 < p[2] < 1e3 and p[1] < 1.0 and not any(np.allclose(p, m[1:], rtol=1e-3) for m in minima):
            minima.append((float(2 * r.cost), *map(float, p)))
    e_inf, d0, phi = np.exp(best.x)
    sse = 2.0 * best.cost
    dof = d.size - 3
    r2 = 1.0 - sse / np.sum((y - y.mean()) ** 2)
    J = best.jac                        # d residual / d log-parameter
    jtj = J.T @ J
    cond = float(np.linalg.cond(jtj))
    notes = []
    stderr = {"e_inf": np.nan, "d0": np.nan, "phi": np.nan}
    corr = np.full((3, 3), np.nan)
    if dof > 0:
        cov_log = np.linalg.pinv(jtj) * sse / dof
        se_log = np.sqrt(np.diag(cov_log))
        stderr = dict(zip(("e_inf", "d0", "phi"), (se_log * np.exp(best.x)).tolist()))   # delta method
        corr = cov_log / np.outer(se_log, se_log)
    if dof < 3:
        notes.append(f"{d.size} points for 3 parameters leave {dof} residual degree(s) of freedom: "
                     "R^2 says little and the standard errors rest on almost nothing")
    off = np.abs(corr[np.triu_indices(3, 1)])
    if np.any(off > 0.99):
        notes.append(f"parameters nearly collinear: |correlation| up to {np.nanmax(off):.4f}")
    if cond > 1e8:
        notes.append(f"J^T J condition number {cond:.3g} > 1e8")
    for n in notes:
        warnings.warn(f"Eq 3 fit is ill-conditioned: {n}", IllConditionedWarning, stacklevel=2)
    return SizeEffectFit(float(e_inf), float(d0), float(phi), float(kp_over_ks), float(r2), stderr, corr, cond,
                         dof, minima, notes)
