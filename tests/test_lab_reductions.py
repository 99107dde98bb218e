import numpy as np
import pytest

from graindem.lab import compression, drop_weight, friction, restitution, rolling, size


def test_static_friction_weighted_by_counts():
    angles = np.radians([20.0, 22.0, 25.0, 21.0])
    counts = [3, 1, 2, 4]
    t = friction.static_friction(angles, counts, ["a", "a", "a", "b"])
    mu_a = np.repeat(np.tan(angles[:3]), counts[:3])
    row = t[t.group == "a"].iloc[0]
    assert row["mean"] == pytest.approx(mu_a.mean()) and row["sd"] == pytest.approx(mu_a.std(ddof=1))
    allmu = np.repeat(np.tan(angles), counts)
    assert t[t.group == "overall"]["mean"].iloc[0] == pytest.approx(allmu.mean())
    assert t[t.group == "mean of groups"]["mean"].iloc[0] == pytest.approx((mu_a.mean() + np.tan(angles[3])) / 2)


def test_rolling_friction_energy_balance():
    # m g l sin(theta) = mu_r m g (l cos(theta) + s)
    theta, l, mu = np.radians(30), 0.02, 0.179
    s = l * np.sin(theta) / mu - l * np.cos(theta)
    assert rolling.rolling_friction(theta, l, s) == pytest.approx(mu)


def test_restitution_from_kinematics():
    g, H, h, e = 9.81, 0.04, 0.2, 0.4
    v1 = e * np.sqrt(2 * g * H)              # rebounds horizontally
    L1 = v1 * np.sqrt(2 * h / g)             # falls h to the landing plane
    assert restitution.restitution(L1, H, h) == pytest.approx(e)


def test_restitution_uses_only_valid_rebounds(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("drop,drop_height [mm],fall_height [mm],rebound_distance [mm],valid\n"
                 "A,40,200,80,1\nA,40,200,500,0\nA,40,200,60,1\n")
    t = restitution.read_restitution_log(p)
    assert t[t.group == "A"]["mean"].iloc[0] == pytest.approx(70 / (2 * np.sqrt(40 * 200)))


def test_equivalent_diameter_and_classes():
    assert size.equivalent_diameter(4.0, 4.0, 4.0) == pytest.approx(4.0)   # a sphere-like grain
    assert size.equivalent_diameter(6.35, 3.5, 2.83) == pytest.approx((6.35 * 6.33**2 / 4) ** (1 / 3))
    np.testing.assert_array_equal(size.assign_size_classes([3.7, 3.9, 4.4, 4.5], [3.68, 4.01, 4.28, 4.44]),
                                  [0, 1, 3, 3])


def _analytic_curve(k=2e5, xc=1e-3, n=2001):
    x = np.linspace(0, xc, n)
    f = k * x**1.5
    x_post = xc + np.linspace(1e-5, 3e-4, 30)
    return np.concatenate([x, x_post]), np.concatenate([f, np.full(30, 0.2 * f[-1])]), k, xc


def test_fracture_point_and_energy_closed_form():
    x, f, k, xc = _analytic_curve()
    # a 5 % dip is not a major drop
    f[1500:1503] *= 0.95
    pt = compression.fracture_point(x, f, drop_fraction=0.3)
    assert pt.displacement == pytest.approx(xc)
    expected = k * xc**2.5 / 2.5
    assert compression.fracture_energy(x, f, pt) == pytest.approx(expected, rel=2e-4)
    pt_sensitive = compression.fracture_point(x, f, drop_fraction=0.04)
    assert pt_sensitive.index == 1499
    with pytest.raises(ValueError, match="never fractures"):
        compression.fracture_point(x[:2001], f[:2001])


def test_rank_probability():
    np.testing.assert_allclose(compression.rank_probability([30.0, 10.0, 20.0]), [2.5 / 3, 0.5 / 3, 1.5 / 3])


def test_impact_energy_and_collision_ratio():
    assert drop_weight.impact_energy(0.032, 0.03, 0.035e-3, g=9.8) == pytest.approx(0.032 * 9.8 * 0.03 / 0.035e-3)
    k = drop_weight.plane_strain_modulus(2e8, 0.42)
    assert k == pytest.approx(2e8 / (1 - 0.42**2))
    assert drop_weight.collision_energy_ratio(1.0, 3.0) == pytest.approx(0.75)
    with pytest.raises(ValueError, match="drop_height"):
        drop_weight.impact_energy(0.032, 0.0, 0.035e-3)


def test_breakage_vs_impacts_keeps_survivors_in_denominator():
    t = drop_weight.breakage_vs_impacts([1, 3, 3, 5], [True, True, False, True])
    np.testing.assert_allclose(t["probability"], [0.25, 0.25, 0.5, 0.5, 0.75])
