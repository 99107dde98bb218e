import numpy as np
import pytest
from scipy import stats
from scipy.optimize import brentq

from graindem import tavares


def test_breakage_probability_is_the_lognormal_cdf():
    E = np.geomspace(10, 1e5, 50)
    expected = stats.lognorm.cdf(E, s=0.32, scale=2069.78)
    np.testing.assert_allclose(tavares.breakage_probability(E, 2069.78, 0.32), expected, rtol=1e-12, atol=1e-15)
    assert tavares.breakage_probability(2069.78, 2069.78, 0.32) == pytest.approx(0.5)


def test_truncated_probability_uses_relative_energy():
    E, e_max = np.array([100.0, 1000.0, 2900.0]), 3000.0
    e_star = e_max * E / (e_max - E)
    expected = stats.norm.cdf((np.log(e_star) - np.log(1500.0)) / 0.4)
    np.testing.assert_allclose(tavares.breakage_probability(E, 1500.0, 0.4, e_max), expected, rtol=1e-9, atol=1e-14)
    assert tavares.breakage_probability(3000.0, 1500.0, 0.4, e_max) == 1.0
    assert tavares.breakage_probability(0.0, 1500.0, 0.4) == 0.0


def test_e50_size_effect_closed_form():
    d = np.array([3.68e-3, 4.44e-3])
    expected = 73.4 / (1 + 0.5) * (1 + (5.34 / np.array([3.68, 4.44])) ** 12.63)
    np.testing.assert_allclose(tavares.e50(d, 73.4, 5.34e-3, 12.63, kp_over_ks=0.5), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="d must be"):
        tavares.e50(-1.0, 73.4, 5.34e-3, 12.63)


@pytest.mark.parametrize("gamma", [0.2, 1.0, 5.0, 40.0])
def test_damage_inverts_the_explicit_form(gamma):
    # Eq 6 is explicit in x for given D: x = D^(5/2γ) (2γ - 5D + 5) / (2γ)
    D = np.linspace(1e-6, 0.999, 300)
    x = D ** (5 / (2 * gamma)) * (2 * gamma - 5 * D + 5) / (2 * gamma)
    np.testing.assert_allclose(tavares.damage(x, gamma), D, atol=1e-11)


def test_damage_matches_brentq_and_edges():
    for x in (0.01, 0.3, 0.9, 0.999):
        ref = brentq(lambda d: d - (10 * x / (15 - 5 * d)) ** 2, 0, 1, xtol=1e-15)
        assert tavares.damage(x, 5.0) == pytest.approx(ref, abs=1e-13)
    assert tavares.damage(0.0, 5.0) == 0.0
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        tavares.damage(1.0, 5.0)


def test_fracture_energy_after_impact():
    e = tavares.fracture_energy_after_impact(np.array([1000.0, 200.0]), 268.8, 5.0)
    assert e[1] == 0.0  # energy above strength: broken
    assert e[0] == pytest.approx(1000.0 * (1 - tavares.damage(0.2688, 5.0)))


def test_t10_closed_form():
    assert tavares.t10(500.0, 2000.0, 50.0, 0.1808) == pytest.approx(50.0 * (1 - np.exp(-0.1808 * 0.25)))


def test_sampling_follows_the_distribution():
    x = tavares.sample_fracture_energy(20000, 2000.0, 0.3, rng=1)
    assert stats.kstest(x, stats.lognorm(s=0.3, scale=2000.0).cdf).pvalue > 0.01
    y = tavares.sample_fracture_energy(20000, 2000.0, 0.3, e_max=4000.0, rng=2)
    assert y.max() < 4000.0
    assert stats.kstest(y, lambda v: tavares.breakage_probability(v, 2000.0, 0.3, 4000.0)).pvalue > 0.01
