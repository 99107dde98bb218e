"""Drop-weight repeated impact on a small population."""
import numpy as np
import pytest

from graindem.experiments import run_experiment
from graindem.lab.drop_weight import impact_energy


def config(e_inf):
    return {
        "drop_weight": {"ball_mass": "32 g", "drop_height": "30 mm", "grains": 4, "max_impacts": 4},
        "wheat": {"density": "1350 kg/m^3", "shear_modulus": "6.484e7 Pa", "poisson": 0.42, "breakage": True,
                  "tavares": {"e_inf": e_inf, "d0": "1 mm", "phi": 1.0, "sigma": 0.32, "gamma": 5.0}},
        "wall": {"density": "7500 kg/m^3", "shear_modulus": "4.5e10 Pa", "poisson": 0.25},
        "contact": {"wheat_wheat": {"restitution": 0.405, "friction": 0.322},
                    "wheat_wall": {"restitution": 0.399, "friction": 0.426}},
    }


def test_population_contract_energy_and_mass(tmp_path):
    r = run_experiment("drop_weight", config("20 J/kg"), seed=2, out_dir=tmp_path)
    assert len(r["impacts_to_fracture"]) == 4 and len(r["breakage_probability"]) == 4
    assert any(i is not None for i in r["impacts_to_fracture"])
    assert np.all(np.diff(r["breakage_probability"]) >= 0)
    m = 1350 * np.pi / 6 * 6.35e-3 * 3.5e-3 * 2.83e-3
    assert r["impact_energy_e1_J_per_kg"] == pytest.approx(impact_energy(0.032, 0.03, m), rel=1e-3)
    assert 0 < r["absorbed_J_per_kg"] <= r["impact_energy_e1_J_per_kg"]
    assert r["mass_balance_kg"] == pytest.approx(0.0, abs=1e-15)
    assert (tmp_path / "impacts.csv").is_file() and (tmp_path / "breakage_probability.png").is_file()


def test_strong_grains_survive():
    r = run_experiment("drop_weight", config("1e6 J/kg"), seed=2)
    assert r["impacts_to_fracture"] == [None] * 4 and r["breakage_probability"][-1] == 0.0
