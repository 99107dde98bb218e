"""Quadratic response surfaces: least squares fit, Design-Expert style ANOVA, solving for a target."""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import optimize, stats

from graindem.calibrate.doe import code, decode

__all__ = ["ResponseSurface", "TargetSolution", "TargetOutsideDesignError", "fit_response_surface"]


class TargetOutsideDesignError(ValueError):
    """The target response cannot be reached inside the design region."""


def _terms(k: int) -> list[tuple[str, str]]:
    """(label with placeholders, patsy formula term) for the full quadratic model in k factors."""
    out = [(f"{{{i}}}", f"x{i}") for i in range(k)]
    out += [(f"{{{i}}}:{{{j}}}", f"x{i}:x{j}") for i, j in combinations(range(k), 2)]
    out += [(f"{{{i}}}^2", f"I(x{i}**2)") for i in range(k)]
    return out


@dataclass(frozen=True)
class TargetSolution:
    target: float
    rule: str
    coded: dict[str, float]
    actual: dict[str, float]
    predicted: float
    prediction_interval: tuple[float, float]   # for one new observation at the chosen point
    confidence: float
    distance_coded: float                      # Euclidean distance from the design centre, coded units
    reachable_range: tuple[float, float]       # min and max of the surface in the region searched


@dataclass
class ResponseSurface:
    response: str
    factors: list[str]
    ranges: dict[str, tuple[float, float]]
    coefficients_coded: pd.Series
    coefficients_actual: pd.Series
    anova: pd.DataFrame
    r2: float
    adj_r2: float
    pred_r2: float
    press: float
    _coded_fit: object
    _actual_fit: object

    def _design(self, df: pd.DataFrame, coded: bool) -> pd.DataFrame:
        missing = [f for f in self.factors if f not in df]
        if missing:
            raise KeyError(f"missing factor columns {missing}; need {self.factors}")
        cols = {}
        for i, f in enumerate(self.factors):
            v = np.asarray(df[f], dtype=float)
            cols[f"x{i}"] = code(v, *self.ranges[f]) if coded else v
        return pd.DataFrame(cols)

    def predict(self, df: pd.DataFrame) -> np.ndarray:
        """Predicted response for factor values in actual units."""
        return np.asarray(self._actual_fit.predict(self._design(df, coded=False)), dtype=float)

    def _predict_coded(self, x: np.ndarray) -> float:
        """The polynomial in coded units, evaluated directly (the solver calls it many times)."""
        b = self.coefficients_coded.to_numpy()
        k = len(self.factors)
        pairs = [x[i] * x[j] for i, j in combinations(range(k), 2)]
        return float(b @ np.concatenate([[1.0], x, pairs, np.asarray(x) ** 2]))

    def prediction_interval(self, point: dict[str, float], confidence: float = 0.95) -> tuple[float, float, float]:
        """(prediction, low, high) of a new observation at point (actual units)."""
        frame = self._design(pd.DataFrame({k: [v] for k, v in point.items()}), coded=True)
        sf = self._coded_fit.get_prediction(frame).summary_frame(alpha=1.0 - confidence)
        return float(sf["mean"].iloc[0]), float(sf["obs_ci_lower"].iloc[0]), float(sf["obs_ci_upper"].iloc[0])

    def solve(self, target: float, fixed: dict[str, float] | None = None, confidence: float = 0.95,
              seed: int = 0) -> TargetSolution:
        """Factor values that give `target`, chosen by an explicit rule.

        The solutions of f(x) = target form a surface, so one point is picked: the one nearest
        the design centre in coded units, inside the design cube [-1, 1]^k, with the factors in
        `fixed` (actual units) held at their values. Raises TargetOutsideDesignError when the
        target is outside the range the surface reaches in that region.
        """
        fixed = dict(fixed or {})
        unknown = set(fixed) - set(self.factors)
        if unknown:
            raise KeyError(f"fixed factors {sorted(unknown)} are not model factors {self.factors}")
        x_fixed = {}
        for name, value in fixed.items():
            c = float(code(value, *self.ranges[name]))
            if not -1 - 1e-12 <= c <= 1 + 1e-12:
                raise TargetOutsideDesignError(
                    f"fixed {name} = {value} lies outside the design range {self.ranges[name]}")
            x_fixed[self.factors.index(name)] = c
        free = [i for i in range(len(self.factors)) if i not in x_fixed]
        if not free:
            raise ValueError("all factors fixed: nothing to solve for")

        def full(z):
            x = np.zeros(len(self.factors))
            x[free] = z
            for i, c in x_fixed.items():
                x[i] = c
            return x

        f = lambda z: self._predict_coded(full(z))  # noqa: E731
        rng = np.random.default_rng(seed)
        starts = [np.zeros(len(free))] + list(rng.uniform(-1, 1, (12, len(free))))
        starts += [np.array(c, dtype=float) for c in np.array(np.meshgrid(*[[-1, 1]] * len(free))).T.reshape(-1, len(free))]
        bounds = [(-1.0, 1.0)] * len(free)
        extremes = [optimize.minimize(g, s, method="L-BFGS-B", bounds=bounds)
                    for g in (f, lambda z: -f(z)) for s in starts]
        lo = min(r.fun for r in extremes[: len(starts)])
        hi = -min(r.fun for r in extremes[len(starts):])
        scale = max(1.0, abs(target))
        if not lo - 1e-9 * scale <= target <= hi + 1e-9 * scale:
            raise TargetOutsideDesignError(
                f"target {self.response} = {target:g} is outside the range [{lo:.4g}, {hi:.4g}] the fitted "
                f"surface reaches in the design region (factors within {self.ranges}"
                + (f", fixed {fixed}" if fixed else "") + ")")
        best = None
        for s in starts + [r.x for r in extremes]:
            r = optimize.minimize(lambda z: z @ z, s, method="SLSQP", bounds=bounds,
                                  constraints=[{"type": "eq", "fun": lambda z: f(z) - target}],
                                  options={"ftol": 1e-12, "maxiter": 500})
            if r.success and abs(f(r.x) - target) < 1e-7 * scale and (best is None or r.fun < best.fun):
                best = r
        if best is None:
            raise RuntimeError(f"no solution found for target {target:g} although it lies in [{lo:.4g}, {hi:.4g}]")
        x = full(best.x)
        point = {n: float(decode(x[i], *self.ranges[n])) for i, n in enumerate(self.factors)}
        pred, pi_lo, pi_hi = self.prediction_interval(point, confidence)
        rule = "nearest to the design centre in coded units, inside the design cube"
        if fixed:
            rule += ", with " + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()) + " fixed"
        return TargetSolution(float(target), rule, {n: float(x[i]) for i, n in enumerate(self.factors)}, point,
                              pred, (pi_lo, pi_hi), confidence, float(np.sqrt(best.fun)), (float(lo), float(hi)))


def _formula(terms: list[str]) -> str:
    return "y ~ " + (" + ".join(terms) if terms else "1")


def _anova(data: pd.DataFrame, labels: list[str], formulas: list[str], full_fit, y: np.ndarray,
           design: np.ndarray) -> pd.DataFrame:
    import statsmodels.formula.api as smf

    sse, df_res = float(full_fit.ssr), float(full_fit.df_resid)
    mse = sse / df_res
    sst = float(np.sum((y - y.mean()) ** 2))
    rows = {"Model": (sst - sse, float(len(formulas)))}
    for label, term in zip(labels, formulas):
        # partial (type III) SS: the rise in residual SS when this one term is dropped
        reduced = smf.ols(_formula([t for t in formulas if t != term]), data).fit()
        rows[label] = (float(reduced.ssr) - sse, 1.0)
    table = pd.DataFrame([(k, ss, df, ss / df) for k, (ss, df) in rows.items()], columns=["source", "SS", "df", "MS"])
    with np.errstate(divide="ignore", invalid="ignore"):
        table["F"] = table["MS"] / np.float64(mse)
    table["p"] = stats.f.sf(table["F"], table["df"], df_res)
    # pure error from replicated factor settings; lack of fit is the rest of the residual
    keys = pd.Series([tuple(np.round(r, 12)) for r in design])
    group_mean = pd.Series(y).groupby(keys).transform("mean").to_numpy()
    ss_pe = float(np.sum((y - group_mean) ** 2))
    df_pe = float(len(y) - keys.nunique())
    extra = [("Residual", sse, df_res, mse, np.nan, np.nan)]
    if df_pe > 0 and df_res - df_pe > 0:
        ss_lof, df_lof = sse - ss_pe, df_res - df_pe
        with np.errstate(divide="ignore", invalid="ignore"):   # exact replicates: F is inf, not an error
            f_lof = float(np.float64(ss_lof / df_lof) / np.float64(ss_pe / df_pe))
        extra += [("Lack of fit", ss_lof, df_lof, ss_lof / df_lof, f_lof, float(stats.f.sf(f_lof, df_lof, df_pe))),
                  ("Pure error", ss_pe, df_pe, ss_pe / df_pe, np.nan, np.nan)]
    else:
        extra += [("Lack of fit", np.nan, np.nan, np.nan, np.nan, np.nan),
                  ("Pure error", np.nan, np.nan, np.nan, np.nan, np.nan)]
    extra.append(("Total", sst, float(len(y) - 1), np.nan, np.nan, np.nan))
    table = pd.concat([table, pd.DataFrame(extra, columns=table.columns)], ignore_index=True)
    return table.set_index("source").rename_axis(None)


def fit_response_surface(df: pd.DataFrame, response: str, factors: list[str],
                         ranges: dict[str, tuple[float, float]] | None = None) -> ResponseSurface:
    """Full quadratic model of `response` in `factors` by least squares (statsmodels formulas).

    Factors are coded to -1..+1 over `ranges` (default: each factor's min and max in df), and
    the ANOVA uses partial (type III) sums of squares in coded units, as Design-Expert prints.
    """
    import statsmodels.formula.api as smf

    missing = [c for c in [response, *factors] if c not in df]
    if missing:
        raise KeyError(f"columns {missing} not in the data; found {list(df.columns)}")
    k = len(factors)
    if k < 2:
        raise ValueError("a quadratic response surface needs at least 2 factors")
    ranges = {f: tuple(map(float, ranges[f])) if ranges else (float(df[f].min()), float(df[f].max()))
              for f in factors}
    for f, (lo, hi) in ranges.items():
        if not lo < hi:
            raise ValueError(f"factor {f!r}: range ({lo}, {hi}) is empty; it must vary in the design")
    y = np.asarray(df[response], dtype=float)
    if not np.all(np.isfinite(y)):
        raise ValueError(f"response {response!r} has non-finite values")
    n_params = 1 + 2 * k + k * (k - 1) // 2
    if len(y) <= n_params:
        raise ValueError(f"{len(y)} runs cannot fit {n_params} coefficients with residual degrees of freedom")
    terms = _terms(k)
    labels = [t.format(*factors) for t, _ in terms]
    formulas = [f for _, f in terms]
    actual = pd.DataFrame({f"x{i}": np.asarray(df[f], dtype=float) for i, f in enumerate(factors)})
    coded = pd.DataFrame({f"x{i}": code(actual[f"x{i}"], *ranges[f]) for i, f in enumerate(factors)})
    actual["y"] = coded["y"] = y
    coded_fit = smf.ols(_formula(formulas), coded).fit()
    actual_fit = smf.ols(_formula(formulas), actual).fit()
    names = ["Intercept"] + labels
    coef_coded = pd.Series(coded_fit.params.to_numpy(), index=names)
    coef_actual = pd.Series(actual_fit.params.to_numpy(), index=names)
    design = coded[[f"x{i}" for i in range(k)]].to_numpy()
    anova = _anova(coded, labels, formulas, coded_fit, y, design)
    leverage = coded_fit.get_influence().hat_matrix_diag
    press = float(np.sum((coded_fit.resid.to_numpy() / (1.0 - leverage)) ** 2))
    sst = float(anova.loc["Total", "SS"])
    return ResponseSurface(response, list(factors), ranges, coef_coded, coef_actual, anova,
                           float(coded_fit.rsquared), float(coded_fit.rsquared_adj), 1.0 - press / sst, press,
                           coded_fit, actual_fit)
