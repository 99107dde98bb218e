"""Uniaxial compression: Hertz between plates, speed scaling, fracture and the curve comparison."""
import math

import numpy as np
import pytest

from graindem.experiments import run_experiment
from graindem.experiments.compression import compare_curves

WHEAT = {"density": "1350 kg/m^3", "shear_modulus": "6.484e7 Pa", "poisson": 0.42}
WALL = {"density": "7500 kg/m^3", "shear_modulus": "4.5e10 Pa", "poisson": 0.25}
CONTACT = {"wheat_wheat": {"restitution": 0.405, "friction": 0.322},
           "wheat_wall": {"restitution": 0.399, "friction": 0.426}}


def young(g, nu):
    return 2.0 * g * (1.0 + nu)


def test_sphere_between_plates_follows_hertz():
    cfg = {"compression": {"speed_scale": 100, "duration": "0.8 s", "max_force": "100 N", "sample_interval": "2 ms"},
           "grains": {"shape": "sphere", "diameter": "4 mm"}, "wheat": WHEAT, "wall": WALL, "contact": CONTACT}
    r = run_experiment("compression", cfg)
    d, f = np.array(r["curve"]).T
    d *= 1e-3
    e_star = 1.0 / ((1 - 0.42**2) / young(6.484e7, 0.42) + (1 - 0.25**2) / young(4.5e10, 0.25))
    hertz = math.sqrt(2.0) / 3.0 * e_star * math.sqrt(2e-3) * d**1.5   # two contacts in series
    sel = (f > 0.1 * f.max()) & (f < 0.9 * f.max())
    assert sel.sum() > 10
    assert np.max(np.abs(f[sel] / hertz[sel] - 1.0)) < 0.02
    assert not r["broken"] and r["mass_balance_kg"] == pytest.approx(0.0, abs=1e-15)


def breakable(scale):
    # a weak grain (E50 ~ 250 J/kg) so it breaks early; same seed -> same sampled strength
    wheat = {**WHEAT, "breakage": True,
             "tavares": {"e_inf": "200 J/kg", "d0": "1 mm", "phi": 1.0, "sigma": 0.32}}
    return {"compression": {"speed_scale": scale, "max_force": "2000 N", "sample_interval": "2 ms"},
            "grains": {"length": "6.35 mm", "width": "3.5 mm", "thickness": "2.83 mm"},
            "wheat": wheat, "wall": WALL, "contact": CONTACT}


@pytest.fixture(scope="module")
def broken():
    return {s: run_experiment("compression", breakable(s), seed=3) for s in (100, 400)}


def test_grain_breaks_and_mass_is_kept(broken):
    r = broken[100]
    assert r["broken"] and r["breakage_events"] >= 1
    assert r["fracture_energy_mJ"] > 0 and r["fracture_displacement_mm"] > 0
    assert r["mass_balance_kg"] == pytest.approx(0.0, abs=1e-12 * r["grain_mass_kg"])


def test_speed_scaling_does_not_change_the_result_materially(broken):
    slow, fast = broken[100], broken[400]
    assert fast["peak_force_N"] == pytest.approx(slow["peak_force_N"], rel=0.03)
    assert fast["fracture_energy_mJ"] == pytest.approx(slow["fracture_energy_mJ"], rel=0.05)


def test_comparison_metrics():
    x = np.linspace(0, 1e-3, 50)
    f = np.where(x < 0.8e-3, 100 * x / 0.8e-3, 10.0)
    p = {"drop_fraction": 0.3, "min_peak_fraction": 0.2}
    same = compare_curves(x, f, x, f, p)
    assert same["rmse_N"] == pytest.approx(0.0, abs=1e-12) and same["r2"] == pytest.approx(1.0)
    off = compare_curves(x, 1.1 * f, x, f, p)
    assert off["peak_force_rel_error"] == pytest.approx(0.1) and off["fracture_energy_rel_error"] == pytest.approx(0.1)


def test_pressing_on_after_fracture_keeps_the_fracture_result(broken):
    # Crushing the fragments for 1.5 mm more must not change what was measured up to fracture
    # (should the overlap guard stop the run there, the result records why instead of failing).
    cfg = breakable(100)
    cfg["compression"] = {**cfg["compression"], "post_fracture_travel": "1.5 mm"}
    r = run_experiment("compression", cfg, seed=3)
    assert r["fracture_energy_mJ"] == pytest.approx(broken[100]["fracture_energy_mJ"], rel=1e-9)
    assert r["peak_force_N"] == pytest.approx(broken[100]["peak_force_N"], rel=1e-9)
    assert r["mass_balance_kg"] == pytest.approx(0.0, abs=1e-12 * r["grain_mass_kg"])
