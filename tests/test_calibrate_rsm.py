import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
import statsmodels.formula.api as smf

from graindem import calibrate
from graindem.calibrate import TargetOutsideDesignError

FACTORS = {"c1": (0.2, 0.6), "c2": (0.25, 0.45), "c3": (0.02, 0.06)}
ROWS = ["Model", "c1", "c2", "c3", "c1:c2", "c1:c3", "c2:c3", "c1^2", "c2^2", "c3^2", "Residual", "Lack of fit",
        "Pure error", "Total"]


def _design_with_response(noise=0.05, seed=0):
    d = calibrate.box_behnken(FACTORS, center=5)
    x = d[[f"{f}_coded" for f in FACTORS]].to_numpy()
    rng = np.random.default_rng(seed)
    y = 31.8 - 0.4 * x[:, 0] + 1.2 * x[:, 1] + 2.6 * x[:, 2] - 0.4 * x[:, 0] * x[:, 1] - 0.7 * x[:, 1] ** 2 \
        - 0.66 * x[:, 2] ** 2 + rng.normal(0, noise, len(x))
    d["angle_deg"] = y
    return d


def test_box_behnken_shape_and_coding():
    d = calibrate.box_behnken(FACTORS, center=5)
    assert len(d) == 17 and (d[["c1_coded", "c2_coded", "c3_coded"]].abs().sum(axis=1) == 0).sum() == 5
    np.testing.assert_allclose(d["c2"], 0.35 + 0.1 * d["c2_coded"])
    with pytest.raises(ValueError, match="low < high"):
        calibrate.box_behnken({"a": (1, 0), "b": (0, 1), "c": (0, 1)})


def test_anova_matches_statsmodels_type3_and_pure_error_by_hand():
    d = _design_with_response()
    fit = calibrate.fit_response_surface(d, "angle_deg", list(FACTORS))
    assert list(fit.anova.index) == ROWS and list(fit.anova.columns) == ["SS", "df", "MS", "F", "p"]
    coded = pd.DataFrame({f: d[f"{f}_coded"] for f in FACTORS}).assign(y=d["angle_deg"])
    ref = smf.ols("y ~ c1 + c2 + c3 + c1:c2 + c1:c3 + c2:c3 + I(c1**2) + I(c2**2) + I(c3**2)", coded).fit()
    a3 = sm.stats.anova_lm(ref, typ=3)
    for ours, theirs in [("c1", "c1"), ("c2:c3", "c2:c3"), ("c3^2", "I(c3 ** 2)")]:
        assert fit.anova.loc[ours, "SS"] == pytest.approx(a3.loc[theirs, "sum_sq"], rel=1e-9)
        assert fit.anova.loc[ours, "p"] == pytest.approx(a3.loc[theirs, "PR(>F)"], rel=1e-6)
    centre = d["angle_deg"].to_numpy()[-5:]
    ss_pe = np.sum((centre - centre.mean()) ** 2)
    assert fit.anova.loc["Pure error", "SS"] == pytest.approx(ss_pe)
    assert fit.anova.loc["Lack of fit", "SS"] == pytest.approx(ref.ssr - ss_pe)
    assert fit.anova.loc["Total", "df"] == 16 and fit.anova.loc["Lack of fit", "df"] == 3
    assert fit.r2 == pytest.approx(ref.rsquared)


def test_predicted_r2_by_leave_one_out():
    d = _design_with_response(noise=0.2, seed=3)
    fit = calibrate.fit_response_surface(d, "angle_deg", list(FACTORS))
    X = np.column_stack([np.ones(17)] + [d[f"{f}_coded"] for f in FACTORS] +
                        [d[f"{a}_coded"] * d[f"{b}_coded"] for a, b in [("c1", "c2"), ("c1", "c3"), ("c2", "c3")]] +
                        [d[f"{f}_coded"] ** 2 for f in FACTORS])
    y = d["angle_deg"].to_numpy()
    press = 0.0
    for i in range(17):
        keep = np.arange(17) != i
        beta = np.linalg.lstsq(X[keep], y[keep], rcond=None)[0]
        press += (y[i] - X[i] @ beta) ** 2
    assert fit.pred_r2 == pytest.approx(1 - press / np.sum((y - y.mean()) ** 2), rel=1e-9)


def test_actual_coefficients_recover_a_known_polynomial():
    d = calibrate.box_behnken(FACTORS, center=3)
    c1, c2, c3 = d["c1"], d["c2"], d["c3"]
    d["y"] = 7.0 + 10 * c1 + 60 * c2 + 290 * c3 - 20 * c1 * c2 - 116 * c1 * c3 + 48 * c2 * c3 - 70 * c2**2 - 1650 * c3**2
    fit = calibrate.fit_response_surface(d, "y", list(FACTORS))
    assert fit.coefficients_actual["c3"] == pytest.approx(290, rel=1e-8)
    assert fit.coefficients_actual["c3^2"] == pytest.approx(-1650, rel=1e-8)
    np.testing.assert_allclose(fit.predict(d), d["y"], rtol=1e-10)


def test_solve_picks_the_point_nearest_the_centre():
    d = _design_with_response(noise=0.05)
    fit = calibrate.fit_response_surface(d, "angle_deg", list(FACTORS))
    sol = fit.solve(30.5)
    assert sol.predicted == pytest.approx(30.5, abs=1e-6)
    lo, hi = sol.prediction_interval
    assert lo <= 30.5 <= hi
    # brute force: no grid point on the level set is closer to the centre
    g = np.linspace(-1, 1, 41)
    X = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    grid = pd.DataFrame({f: 0.5 * sum(FACTORS[f]) + X[:, i] * 0.5 * (FACTORS[f][1] - FACTORS[f][0])
                         for i, f in enumerate(FACTORS)})
    near = np.abs(fit.predict(grid) - 30.5) < 0.02
    assert sol.distance_coded <= np.min(np.linalg.norm(X[near], axis=1)) + 0.03
    fixed = fit.solve(30.5, fixed={"c1": 0.5})
    assert fixed.actual["c1"] == 0.5 and fixed.predicted == pytest.approx(30.5, abs=1e-6)


def test_solve_refuses_targets_outside_the_design_region():
    d = _design_with_response(noise=0.0)
    fit = calibrate.fit_response_surface(d, "angle_deg", list(FACTORS))
    with pytest.raises(TargetOutsideDesignError, match="outside the range"):
        fit.solve(45.0)
    with pytest.raises(TargetOutsideDesignError, match="outside the design range"):
        fit.solve(30.0, fixed={"c1": 0.9})
