import warnings

import numpy as np
import pytest
from scipy import stats

from graindem import calibrate, tavares
from graindem.calibrate.damage import breakage_by_impact, impacts_to_fracture


def test_lognormal_fit_recovers_parameters_and_mle_is_closed_form():
    x = stats.lognorm.rvs(s=0.34, scale=2120.0, size=3000, random_state=7)
    rank = calibrate.fit_lognormal(x)
    assert rank.e50 == pytest.approx(2120.0, rel=0.02) and rank.sigma == pytest.approx(0.34, rel=0.05)
    mle = calibrate.fit_lognormal(x, method="mle")
    assert mle.e50 == pytest.approx(np.exp(np.mean(np.log(x))))
    assert mle.sigma == pytest.approx(np.std(np.log(x)))
    assert mle.ks_pvalue > 0.01 and rank.r2 > 0.99
    # a sample far from log-normal fails the KS test
    assert calibrate.fit_lognormal(np.r_[np.full(50, 1000.0), np.full(50, 5000.0)]).ks_pvalue < 0.01


def test_weighted_e50_means():
    e, w = np.array([1000.0, 4000.0]), np.array([0.5, 0.5])
    assert calibrate.weighted_e50(e, w) == 2500.0
    assert calibrate.weighted_e50(e, w, "geometric") == pytest.approx(2000.0)
    # the median of a 50/50 mixture of two log-normals with the same sigma is their geometric mean
    assert calibrate.weighted_e50(e, w, "mixture", [0.3, 0.3]) == pytest.approx(2000.0, rel=1e-9)
    with pytest.raises(ValueError, match="sum to 1"):
        calibrate.weighted_e50(e, [0.5, 0.6])


def test_size_effect_recovers_known_parameters():
    d = np.array([2.0, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0]) * 1e-3
    y = tavares.e50(d, 1600.0, 3.5e-3, 8.4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")        # well posed: no warning expected
        fit = calibrate.fit_size_effect(d, y)
    assert (fit.e_inf, fit.d0, fit.phi) == pytest.approx((1600.0, 3.5e-3, 8.4), rel=1e-5)
    assert fit.r2 == pytest.approx(1.0)


def test_size_effect_warns_when_ill_conditioned():
    d = np.array([3.68, 4.01, 4.28, 4.44]) * 1e-3
    e = np.array([2710.97, 2120.32, 1965.70, 1804.21])
    with pytest.warns(calibrate.IllConditionedWarning, match="1 residual degree"):
        fit = calibrate.fit_size_effect(d, e)
    # independent check: scipy curve_fit from the same optimum's neighbourhood
    from scipy.optimize import curve_fit

    f = lambda dd, a, b, c: a * (1 + (b / dd) ** c)  # noqa: E731
    p, _ = curve_fit(f, d, e, p0=(1000.0, 3e-3, 6.0), maxfev=20000)
    assert (fit.e_inf, fit.d0, fit.phi) == pytest.approx(tuple(p), rel=1e-4)
    assert fit.dof == 1 and np.isfinite(fit.stderr["phi"])


def test_breakage_by_impact_matches_monte_carlo():
    e0 = tavares.sample_fracture_energy(20000, 1500.0, 0.3, rng=4)
    n = impacts_to_fracture(e0, 300.0, 3.0, 40)
    empirical = np.array([(n <= k).mean() for k in range(1, 41)])
    model = breakage_by_impact(40, 300.0, 1500.0, 0.3, 3.0)
    assert np.max(np.abs(model - empirical)) < 0.015
    assert np.all(np.diff(model) >= 0)


def test_gamma_fit_recovers_the_generating_value():
    impacts = np.arange(1, 81)
    observed = breakage_by_impact(80, 268.8, 2069.78, 0.32, 5.0)
    fit = calibrate.fit_damage_gamma(impacts, observed, 268.8, 2069.78, 0.32)
    assert fit.gamma == pytest.approx(5.0, rel=1e-3)


def test_t10_fit():
    x = np.linspace(0.2, 5.0, 12)
    y = tavares.t10(x, 1.0, 50.0, 0.1808)
    fit = calibrate.fit_t10(x, y)
    assert (fit.a, fit.b) == pytest.approx((50.0, 0.1808), rel=1e-5)
